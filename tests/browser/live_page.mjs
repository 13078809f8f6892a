// Drives Debian's headless Chromium against a running live view (test-only tool, run by
// tests/e2e/test_browser.cpp): the page loads, the image updates, the read-outs change,
// the photo button saves a file, and a screenshot is written.
//   node live_page.mjs URL TOKEN SCREENSHOT.png
import { chromium } from "playwright-core";

const [url, token, shot] = process.argv.slice(2);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const result = { imageChanged: false, readoutsChanged: false, photo: "", wrongToken: "", errors: [] };

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on("pageerror", (e) => result.errors.push(String(e)));
  // The browser logs the 403 of the deliberate wrong-token request; anything else counts.
  page.on("console", (m) => {
    if (m.type() === "error" && !m.text().includes("status of 403")) result.errors.push(m.text());
  });
  await page.goto(url, { waitUntil: "domcontentloaded", timeout: 15000 });

  // The stream shows pictures, and they change.
  await page.waitForFunction(() => document.getElementById("stream").naturalWidth > 0, null, { timeout: 15000 });
  const first = await page.locator("#stream").screenshot();
  let later = first;
  for (let i = 0; i < 20 && later.equals(first); i++) {
    await sleep(250);
    later = await page.locator("#stream").screenshot();
  }
  result.imageChanged = !later.equals(first);

  // The read-outs fill in and move on.
  await page.waitForFunction(() => document.getElementById("seq").textContent !== "-", null, { timeout: 15000 });
  // The attitude as shown: roll alone can sit still to 0.01 deg for a second at the top of
  // its wobble (seen once), so all three angles, over up to 5 s.
  const attitude = async () =>
    [await page.textContent("#roll"), await page.textContent("#pitch"), await page.textContent("#yaw")].join(" ");
  const seq1 = await page.textContent("#seq"), att1 = await attitude();
  let seq2 = seq1, att2 = att1;
  for (let i = 0; i < 10 && (seq2 === seq1 || att2 === att1); i++) {
    await sleep(500);
    seq2 = await page.textContent("#seq");
    att2 = await attitude();
  }
  result.seq = [seq1, seq2];
  result.attitude = [att1, att2];
  result.readoutsChanged = seq1 !== seq2 && att1 !== att2;
  result.connection = await page.textContent("#conn");

  // A wrong token is refused, the right one saves a photo.
  await page.fill("#token", token + "-wrong");
  await page.click("#photo");
  await page.waitForFunction(() => document.getElementById("result").textContent.startsWith("error"), null, { timeout: 10000 });
  result.wrongToken = await page.textContent("#result");
  await page.fill("#token", token);
  await page.click("#photo-overlay");
  await page.waitForFunction(() => document.getElementById("result").textContent.startsWith("saved: "), null, { timeout: 10000 });
  result.photo = (await page.textContent("#result")).slice("saved: ".length);

  await sleep(1500);  // let the plots gather a little history for the screenshot
  await page.screenshot({ path: shot, fullPage: true });
} catch (e) {
  result.errors.push(String(e));
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
const ok = result.imageChanged && result.readoutsChanged && result.photo && result.wrongToken.startsWith("error 403") &&
           result.errors.length === 0;
process.exit(ok ? 0 : 1);

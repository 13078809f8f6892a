// The live view over real HTTP on 127.0.0.1 (ephemeral port), fed by a synthetic loop:
// page, server-sent read-outs, MJPEG parts, tokens, malformed requests, viewer limits,
// a client that never reads, video and raw recording through HTTP and the control socket.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "liveview/live_view.hpp"
#include "recording/jpeg_codec.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"
#include "temp_dir.hpp"

namespace tagtruth::firmware {
namespace {

using tagtruth::testing::TempDir;

using namespace std::chrono_literals;

// Stands in for the real loop: frames with a moving pattern and a slowly turning
// attitude, one tag, offered as fast as `period` allows.
class SyntheticLoop {
 public:
  SyntheticLoop(LiveView& view, int w, int h, std::chrono::microseconds period)
      : view_(view), w_(w), h_(h), pixels_(static_cast<std::size_t>(w) * h) {
    thread_ = std::thread([this, period] {
      std::uint64_t seq = 0;
      while (!stop_) {
        ++seq;
        for (int y = 0; y < h_; ++y)
          for (int x = 0; x < w_; ++x)
            pixels_[y * w_ + x] = static_cast<std::uint8_t>(
                ((x + static_cast<int>(seq)) / 20 + y / 20) % 2 ? 200 : 40);
        hal::Frame f;
        f.pixels = pixels_.data();
        f.width = w_;
        f.height = h_;
        f.stride = w_;
        f.sequence = seq;
        f.capture_time_ns = posix::monotonicNs();
        core::AttitudeSample s;
        s.sequence = seq;
        s.capture_time_ns = f.capture_time_ns;
        s.attitude.roll = core::deg2rad(10.0 * std::sin(static_cast<double>(seq) * 0.05));
        s.attitude.yaw = core::deg2rad(static_cast<double>(seq % 360) - 180.0);
        s.has_measurement = seq % 3 != 0;
        s.measured = s.attitude;
        s.tags_used = 1;
        s.flags = core::kFlagFilterInitialised | core::kFlagCalibrated |
                  (seq % 10 == 0 ? core::kFlagOutlierRejected : 0u);
        core::DetectionSet d;
        core::TagDetection t;
        t.id = 7;
        t.corners_px = {core::Vec2(40, 40), core::Vec2(120, 40), core::Vec2(120, 120),
                        core::Vec2(40, 120)};
        (void)d.push(t);
        view_.offer(f, s, d);
        offers_.fetch_add(1);
        std::this_thread::sleep_for(period);
      }
    });
  }
  ~SyntheticLoop() {
    stop_ = true;
    thread_.join();
  }
  std::uint64_t offers() const { return offers_.load(); }

 private:
  LiveView& view_;
  int w_, h_;
  std::vector<std::uint8_t> pixels_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> offers_{0};
  std::thread thread_;
};

int connectTo(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

// Reads until `until` returns true on the data so far, the peer closes, or the timeout.
std::string readUntil(int fd, const std::function<bool(const std::string&)>& until,
                      std::chrono::milliseconds timeout = 5000ms) {
  std::string data;
  const auto end = std::chrono::steady_clock::now() + timeout;
  char buf[65536];
  while (!until(data) && std::chrono::steady_clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;
    const ssize_t n = read(fd, buf, sizeof buf);
    if (n <= 0) break;
    data.append(buf, static_cast<std::size_t>(n));
  }
  return data;
}

struct Reply {
  int status = 0;
  std::string headers, body;
};

// One request on its own connection; the server closes it (Connection: close).
Reply request(int port, const std::string& raw) {
  Reply r;
  const int fd = connectTo(port);
  if (fd < 0) return r;
  (void)!write(fd, raw.data(), raw.size());
  // Until the peer closes or the response is complete (keep-alive leaves it open).
  const std::string data = readUntil(
      fd,
      [](const std::string& d) {
        const std::size_t split = d.find("\r\n\r\n");
        if (split == std::string::npos) return false;
        const std::size_t cl = d.find("Content-Length: ");
        if (cl == std::string::npos || cl > split) return false;
        return d.size() >= split + 4 + std::stoul(d.substr(cl + 16));
      },
      12000ms);  // longer than the server's 5 s read timeout, which some bad requests wait out
  close(fd);
  const std::size_t split = data.find("\r\n\r\n");
  if (data.rfind("HTTP/1.1 ", 0) == 0) r.status = std::atoi(data.c_str() + 9);
  r.headers = data.substr(0, split);
  if (split != std::string::npos) r.body = data.substr(split + 4);
  return r;
}

Reply get(int port, const std::string& path) {
  return request(port, "GET " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
}

Reply post(int port, const std::string& path, const std::string& token_header = "") {
  return request(port, "POST " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" +
                           token_header + "Content-Length: 0\r\n\r\n");
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The text after `key` up to the next `end` (std::regex is avoided: GCC 12 warns inside
// it under the sanitizers).
std::string between(const std::string& text, const std::string& key, char end,
                    std::size_t from = 0) {
  const std::size_t k = text.find(key, from);
  if (k == std::string::npos) return {};
  const std::size_t start = k + key.size();
  return text.substr(start, text.find(end, start) - start);
}

// The JSON "message" of an action reply.
std::string message(const Reply& r) {
  return between(r.body, "\"message\":\"", '"');
}

const char* const kRecordingToml = "[camera]\nsource = \"sim\"\n";

class LiveViewHttp : public ::testing::Test {
 protected:
  void SetUp() override {
    config_.bind_address = "127.0.0.1";
    config_.port = 0;
    config_.token = "s3cret-token";
    config_.capture_dir = dir_ / "captures";
    config_.stream_width = 160;
    config_.stream_fps = 30;
    config_.max_streams = 2;
    config_.max_event_clients = 3;
    config_.write_timeout_s = 1;
    config_.events_hz = 20;
    config_.control_socket = dir_ / "control.sock";
    config_.max_width = 320;
    config_.max_height = 240;
    K_.width = 320;
    K_.height = 240;
  }
  void startView() {
    view_ = std::make_unique<LiveView>(config_, K_, kRecordingToml);
    std::string error;
    ASSERT_TRUE(view_->start(error)) << error;
    port_ = view_->port();
    loop_ = std::make_unique<SyntheticLoop>(*view_, 320, 240, 5ms);
  }
  void TearDown() override {
    loop_.reset();
    if (view_) view_->stop();
  }
  std::string control(const std::string& line) {
    const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strcpy(a.sun_path, config_.control_socket.c_str());
    if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      close(fd);
      return "connect failed";
    }
    (void)!write(fd, (line + "\n").data(), line.size() + 1);
    const std::string reply =
        readUntil(fd, [](const std::string& d) { return d.find('\n') != std::string::npos; });
    close(fd);
    return reply;
  }

  TempDir dir_;
  LiveViewConfig config_;
  core::CameraIntrinsics K_;
  std::unique_ptr<LiveView> view_;
  std::unique_ptr<SyntheticLoop> loop_;
  int port_ = 0;
  const std::string auth_ = "Authorization: Bearer s3cret-token\r\n";
};

TEST_F(LiveViewHttp, ServesThePageSelfContained) {
  startView();
  const Reply r = get(port_, "/");
  EXPECT_EQ(r.status, 200);
  EXPECT_NE(r.headers.find("Content-Type: text/html"), std::string::npos);
  EXPECT_NE(r.body.find("<title>tagtruth live</title>"), std::string::npos);
  EXPECT_NE(r.body.find("new EventSource(\"/events\")"), std::string::npos);
  EXPECT_EQ(r.body.find("http://"), std::string::npos);  // nothing fetched from elsewhere
  EXPECT_EQ(r.body.find("https://"), std::string::npos);
  EXPECT_EQ(get(port_, "/no-such-page").status, 404);
}

TEST_F(LiveViewHttp, EventsCarryChangingReadouts) {
  startView();
  const int fd = connectTo(port_);
  const std::string req = "GET /events HTTP/1.1\r\nHost: x\r\n\r\n";
  (void)!write(fd, req.data(), req.size());
  auto count = [](const std::string& d) {
    int n = 0;
    for (std::size_t p = d.find("\ndata: {"); p != std::string::npos;
         p = d.find("\ndata: {", p + 1))
      ++n;
    return n;
  };
  const std::string data = readUntil(fd, [&](const std::string& d) { return count(d) >= 4; });
  close(fd);
  EXPECT_NE(data.find("Content-Type: text/event-stream"), std::string::npos);
  EXPECT_NE(data.find("event: history\ndata: ["), std::string::npos);
  ASSERT_GE(count(data), 4) << data.substr(0, 500);
  // The frame sequence and the roll read-out advance from event to event.
  std::vector<long> seqs;
  for (std::size_t p = data.find("\"seq\":"); p != std::string::npos;
       p = data.find("\"seq\":", p + 1))
    seqs.push_back(std::stol(data.substr(p + 6)));
  ASSERT_GE(seqs.size(), 4u);
  EXPECT_GT(seqs.back(), seqs.front());
  for (const char* key :
       {"\"attitude\":[", "\"body_rates\":[", "\"euler_rates\":[", "\"sigma\":[", "\"tags\":1",
        "\"calibrated\":true", "\"fps\":", "\"latency_ms\":", "\"drops\":0",
        "\"outliers\":", "\"pivot\":\"learning\"", "\"pivot_prior\":false"})
    EXPECT_NE(data.find(key), std::string::npos) << key;
}

TEST_F(LiveViewHttp, StreamPartsAreJpegsOfTheConfiguredSize) {
  startView();
  const int fd = connectTo(port_);
  const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
  (void)!write(fd, req.data(), req.size());
  auto parts = [](const std::string& d) {
    int n = 0;
    for (std::size_t p = d.find("--tagtruthframe\r\n"); p != std::string::npos;
         p = d.find("--tagtruthframe\r\n", p + 1))
      ++n;
    return n;
  };
  const std::string data = readUntil(fd, [&](const std::string& d) { return parts(d) >= 4; });
  close(fd);
  EXPECT_NE(data.find("Content-Type: multipart/x-mixed-replace; boundary=tagtruthframe"),
            std::string::npos);
  // Check each complete part: its Content-Length bytes are a decodable 160x120 JPEG.
  int checked = 0;
  std::size_t p = data.find("--tagtruthframe\r\n");
  std::vector<std::vector<std::uint8_t>> frames;
  while (p != std::string::npos) {
    const std::size_t cl = data.find("Content-Length: ", p);
    const std::size_t body = data.find("\r\n\r\n", p);
    if (cl == std::string::npos || body == std::string::npos) break;
    const std::size_t len = std::stoul(data.substr(cl + 16));
    if (body + 4 + len + 2 > data.size()) break;
    std::vector<std::uint8_t> grey;
    int w = 0, h = 0;
    ASSERT_TRUE(decodeJpegGrey(reinterpret_cast<const std::uint8_t*>(data.data() + body + 4), len,
                               grey, w, h));
    EXPECT_EQ(w, 160);
    EXPECT_EQ(h, 120);
    EXPECT_EQ(data.substr(body + 4 + len, 2), "\r\n");
    frames.push_back(grey);
    ++checked;
    p = data.find("--tagtruthframe\r\n", body + 4 + len);
  }
  ASSERT_GE(checked, 3);
  EXPECT_NE(frames.front(), frames.back());  // the picture moves
}

TEST_F(LiveViewHttp, ActionsNeedTheToken) {
  startView();
  Reply r = post(port_, "/api/photo");
  EXPECT_EQ(r.status, 401);
  EXPECT_NE(r.headers.find("WWW-Authenticate: Bearer"), std::string::npos);
  r = post(port_, "/api/photo", "Authorization: Bearer wrong\r\n");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(message(r), "wrong token");
  r = post(port_, "/api/video/start", "X-Tagtruth-Token: s3cret-tokeN\r\n");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(get(port_, "/api/photo").status, 405);  // viewing never acts

  r = post(port_, "/api/photo?overlay=1", auth_);
  ASSERT_EQ(r.status, 200) << r.body;
  const std::string path = message(r);
  EXPECT_EQ(path.rfind(config_.capture_dir + "/photo_overlay_", 0), 0u) << path;
  const std::string jpeg = readFile(path);
  int w = 0, h = 0;
  ASSERT_TRUE(
      jpegDimensions(reinterpret_cast<const std::uint8_t*>(jpeg.data()), jpeg.size(), w, h));
  EXPECT_EQ(w, 320);  // photos are full size
  r = post(port_, "/api/photo?overlay=0&path=/etc/passwd", "X-Tagtruth-Token: s3cret-token\r\n");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(message(r).rfind(config_.capture_dir + "/photo_2", 0), 0u);  // server picks names
}

TEST_F(LiveViewHttp, WithoutATokenConfiguredActionsAreRefused) {
  config_.token.clear();
  startView();
  const Reply r = post(port_, "/api/photo", auth_);
  EXPECT_EQ(r.status, 403);
  EXPECT_NE(message(r).find("no [liveview] token"), std::string::npos);
}

TEST_F(LiveViewHttp, MalformedRequestsGet4xx) {
  startView();
  EXPECT_EQ(request(port_, "GARBAGE\r\n\r\n").status, 400);
  EXPECT_EQ(request(port_, "GET / HTTP/9.9 extra\r\n\r\n").status, 400);
  EXPECT_EQ(request(port_, "POST /api/photo HTTP/1.1\r\nHost: x\r\n" + auth_ +
                               "Content-Length: 10000000\r\n\r\n")
                .status,
            413);
  std::string huge_header =
      "GET / HTTP/1.1\r\nHost: x\r\nX-Long: " + std::string(20000, 'a') + "\r\n\r\n";
  const int status = request(port_, huge_header).status;
  EXPECT_TRUE(status == 0 || (status >= 400 && status < 500)) << status;  // refused or closed
  // The server still answers after all that.
  EXPECT_EQ(get(port_, "/status.json").status, 200);
}

// A POST that does not say how long its body is (curl -X POST without data sends none)
// would make cpp-httplib read until its 5 s timeout and answer 400; the gate answers 411
// with what to send. The header name is case-insensitive, and a Content-Length of 0 passes.
TEST_F(LiveViewHttp, APostWithoutContentLengthGets411) {
  startView();
  const auto bare = request(port_, "POST /api/video/stop HTTP/1.1\r\nHost: x\r\n" + auth_ + "\r\n");
  EXPECT_EQ(bare.status, 411);
  const auto lower = request(
      port_, "POST /api/video/stop HTTP/1.1\r\nHost: x\r\n" + auth_ + "content-length: 0\r\n\r\n");
  EXPECT_NE(lower.status, 411);
  EXPECT_GE(lower.status, 200);
  EXPECT_EQ(get(port_, "/status.json").status, 200);
}

TEST_F(LiveViewHttp, TooManyViewersGet503) {
  startView();
  std::vector<int> fds;
  for (int i = 0; i < 2; ++i) {
    const int fd = connectTo(port_);
    const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
    (void)!write(fd, req.data(), req.size());
    const std::string head =
        readUntil(fd, [](const std::string& d) { return d.find("\r\n\r\n") != std::string::npos; });
    EXPECT_EQ(head.rfind("HTTP/1.1 200", 0), 0u) << head;
    fds.push_back(fd);
  }
  EXPECT_EQ(view_->streamViewers(), 2);
  const Reply third = get(port_, "/stream.mjpg");
  EXPECT_EQ(third.status, 503);
  EXPECT_NE(third.headers.find("Retry-After"), std::string::npos);
  for (int fd : fds) close(fd);
  // The slots come back once the server notices the viewers left.
  for (int i = 0; i < 100 && view_->streamViewers() > 0; ++i) std::this_thread::sleep_for(50ms);
  EXPECT_EQ(view_->streamViewers(), 0);
}

// A viewer that never reads: its socket fills, its HTTP thread times out and drops it.
// Meanwhile the loop keeps offering frames (offer() never waits on the viewer).
TEST_F(LiveViewHttp, AClientThatNeverReadsIsDroppedAndDoesNotStallTheLoop) {
  config_.stream_width = 0;  // full-size frames fill the socket faster
  config_.stream_fps = 60;
  startView();
  const int fd = connectTo(port_);
  int small = 4096;
  setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
  (void)!write(fd, req.data(), req.size());
  for (int i = 0; i < 100 && view_->streamViewers() == 0; ++i) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(view_->streamViewers(), 1);
  const std::uint64_t before = loop_->offers();
  // Dropped after the 1 s write timeout once the buffers are full.
  for (int i = 0; i < 200 && view_->streamViewers() > 0; ++i) std::this_thread::sleep_for(50ms);
  EXPECT_EQ(view_->streamViewers(), 0);
  EXPECT_GT(loop_->offers(), before + 50);  // the loop ran on while the viewer was stuck
  close(fd);
  // And a fresh viewer gets frames.
  const int fd2 = connectTo(port_);
  (void)!write(fd2, req.data(), req.size());
  const std::string data = readUntil(
      fd2, [](const std::string& d) { return d.find("Content-Length") != std::string::npos; });
  close(fd2);
  EXPECT_NE(data.find("Content-Type: image/jpeg"), std::string::npos);
}

int ffprobeFrames(const std::string& path) {
  if (std::system("command -v ffprobe >/dev/null 2>&1") != 0) return -1;
  const std::string cmd =
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
      "stream=nb_read_frames -of csv=p=0 '" +
      path + "' 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  char buf[128] = {0};
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, p);
  pclose(p);
  return std::atoi(std::string(buf, n).c_str());
}

TEST_F(LiveViewHttp, VideoStartStopOverHttp) {
  config_.video_fps = 20;
  startView();
  Reply r = post(port_, "/api/video/start", auth_);
  ASSERT_EQ(r.status, 200) << r.body;
  const std::string path = message(r);
  EXPECT_EQ(post(port_, "/api/video/start", auth_).status, 409);  // one at a time
  std::this_thread::sleep_for(700ms);
  r = post(port_, "/api/video/stop", auth_);
  ASSERT_EQ(r.status, 200) << r.body;
  const std::string msg = message(r);
  const std::string count = between(msg, " (", ' ');
  ASSERT_FALSE(count.empty()) << msg;
  const int frames = std::stoi(count);
  EXPECT_GT(frames, 3);
  EXPECT_EQ(post(port_, "/api/video/stop", auth_).status, 409);
  const int probed = ffprobeFrames(path);
  if (probed == -1) GTEST_SKIP() << "ffprobe not installed";
  EXPECT_EQ(probed, frames);
}

TEST_F(LiveViewHttp, ControlSocketRunsTheSameActions) {
  startView();
  std::string reply = control("raw start");
  ASSERT_EQ(reply.rfind("ok " + config_.capture_dir + "/raw_", 0), 0u) << reply;
  const std::string dir = reply.substr(3, reply.size() - 4);
  EXPECT_EQ(control("raw start").rfind("error raw: already recording", 0), 0u);
  std::this_thread::sleep_for(300ms);
  reply = control("raw stop");
  ASSERT_EQ(reply.rfind("ok " + dir + " (", 0), 0u) << reply;
  const int frames = std::atoi(reply.c_str() + 3 + dir.size() + 2);
  EXPECT_GT(frames, 5);
  // Every listed frame is there; the configuration was copied.
  const std::string listing = readFile(dir + "/timestamps.csv");
  EXPECT_EQ(std::count(listing.begin(), listing.end(), '\n'), frames + 1);
  // The configuration was copied as given (Config::recording_toml, which has no token:
  // tests/unit/test_config.cpp).
  EXPECT_EQ(readFile(dir + "/config.toml"), kRecordingToml);
  EXPECT_EQ(control("photo").rfind("ok " + config_.capture_dir + "/photo_", 0), 0u);
  EXPECT_EQ(control("format c:").rfind("error unknown command", 0), 0u);
  EXPECT_EQ(control("status").rfind("ok {\"t\":", 0), 0u);
}

TEST_F(LiveViewHttp, PortInUseIsAClearError) {
  startView();
  LiveViewConfig second = config_;
  second.port = port_;
  second.control_socket.clear();
  LiveView other(second, K_, "");
  std::string error;
  EXPECT_FALSE(other.start(error));
  EXPECT_NE(error.find("cannot listen on 127.0.0.1:" + std::to_string(port_)), std::string::npos)
      << error;
}

// The read-outs carry the tracking detector's state and the tag-size warning, as the
// loop hands them over with each frame.
TEST_F(LiveViewHttp, StatusShowsTheTrackingStateAndTheTagSizeWarning) {
  view_ = std::make_unique<LiveView>(config_, K_, "");
  std::string error;
  ASSERT_TRUE(view_->start(error)) << error;
  port_ = view_->port();
  std::vector<std::uint8_t> pixels(320 * 240, 100);
  DetectorStatus detector;
  detector.tracking = "lost";
  detector.full_search = true;
  detector.decimate = 1.0;
  detector.tags_too_small = true;
  std::snprintf(detector.tag_size, sizeof(detector.tag_size),
                "smallest tag: id 3; WARNING: move the camera closer (1.50 m or less)");
  std::string body;
  const auto end = std::chrono::steady_clock::now() + 5s;
  for (std::uint64_t seq = 1; std::chrono::steady_clock::now() < end; ++seq) {
    hal::Frame f;
    f.pixels = pixels.data();
    f.width = 320;
    f.height = 240;
    f.stride = 320;
    f.sequence = seq;
    f.capture_time_ns = posix::monotonicNs();
    core::AttitudeSample s;
    s.sequence = seq;
    core::DetectionSet d;
    view_->offer(f, s, d, nullptr, &detector);
    std::this_thread::sleep_for(20ms);
    body = get(port_, "/status.json").body;
    if (body.find("\"tracking\":\"lost\"") != std::string::npos) break;
  }
  EXPECT_NE(body.find("\"tracking\":\"lost\""), std::string::npos) << body;
  EXPECT_NE(body.find("\"full_search\":true"), std::string::npos) << body;
  EXPECT_NE(body.find("\"tags_too_small\":true"), std::string::npos) << body;
  EXPECT_NE(body.find("move the camera closer"), std::string::npos) << body;
}

// Slow loris: a score of clients each sending one header line now and then. They wait in
// the gate, not on the server's threads: /status.json still answers, and stop() closes
// them all instead of waiting for them.
TEST_F(LiveViewHttp, SlowHeadersNeitherLockThePageNorHoldUpStop) {
  config_.header_timeout_s = 60;  // the deadline is not what saves the page here
  startView();
  std::atomic<bool> done{false};
  std::vector<int> slow;
  for (int i = 0; i < 20; ++i) {
    const int fd = connectTo(port_);
    ASSERT_GE(fd, 0);
    (void)!write(fd, "GET / HTTP/1.1\r\n", 16);
    slow.push_back(fd);
  }
  std::thread drip([&] {
    while (!done.load()) {
      for (const int fd : slow) (void)!send(fd, "X-Slow: 1\r\n", 11, MSG_NOSIGNAL);
      std::this_thread::sleep_for(200ms);
    }
  });
  std::this_thread::sleep_for(300ms);
  for (int i = 0; i < 3; ++i) {
    const Reply r = get(port_, "/status.json");
    EXPECT_EQ(r.status, 200) << "locked out by slow clients";
  }
  // stop() returns while the slow clients are still dripping.
  std::atomic<bool> stopped{false};
  std::thread stopper([&] {
    view_->stop();
    stopped = true;
  });
  for (int i = 0; i < 100 && !stopped.load(); ++i) std::this_thread::sleep_for(100ms);
  EXPECT_TRUE(stopped.load()) << "stop() waited for the slow clients";
  done = true;
  drip.join();
  for (const int fd : slow) close(fd);
  stopper.join();
}

TEST_F(LiveViewHttp, AHeadNotCompleteInTimeGets408AndIsClosed) {
  config_.header_timeout_s = 0.5;
  startView();
  const int fd = connectTo(port_);
  ASSERT_GE(fd, 0);
  (void)!write(fd, "GET /status.json HTTP/1.1\r\nHost: x\r\n", 36);
  const std::string data = readUntil(
      fd, [](const std::string&) { return false; }, 4000ms);
  close(fd);
  EXPECT_EQ(data.rfind("HTTP/1.1 408", 0), 0u) << data;
  EXPECT_EQ(get(port_, "/status.json").status, 200);
}

TEST_F(LiveViewHttp, HalfOpenConnectionsAreBoundedOldestFirst) {
  config_.max_pending = 4;
  startView();
  std::vector<int> idle;
  for (int i = 0; i < 8; ++i) {
    idle.push_back(connectTo(port_));
    std::this_thread::sleep_for(20ms);  // accepted in this order
  }
  // The four oldest were dropped for the newer ones: they read end of stream.
  for (int i = 0; i < 4; ++i) {
    pollfd p{idle[static_cast<std::size_t>(i)], POLLIN, 0};
    ASSERT_EQ(poll(&p, 1, 4000), 1) << "connection " << i << " still held";
    char c;
    EXPECT_EQ(read(idle[static_cast<std::size_t>(i)], &c, 1), 0) << "connection " << i;
  }
  pollfd newest{idle[7], POLLIN, 0};
  EXPECT_EQ(poll(&newest, 1, 200), 0) << "the newest connection was dropped";
  // A complete request still gets through (it evicts the oldest idle one to get in).
  EXPECT_EQ(get(port_, "/status.json").status, 200);
  for (const int fd : idle) close(fd);
}

// A client that half-closes after its request (`nc -N`, scripts) still gets the reply.
TEST_F(LiveViewHttp, AHalfClosedRequestStillGetsItsReply) {
  startView();
  for (int i = 0; i < 20; ++i) {
    const int fd = connectTo(port_);
    ASSERT_GE(fd, 0);
    const std::string req = "GET /status.json HTTP/1.1\r\nHost: x\r\n\r\n";
    (void)!write(fd, req.data(), req.size());
    shutdown(fd, SHUT_WR);
    const std::string data = readUntil(
        fd, [](const std::string&) { return false; }, 5000ms);
    close(fd);
    EXPECT_EQ(data.rfind("HTTP/1.1 200", 0), 0u) << "attempt " << i << ": " << data;
  }
}

}  // namespace
}  // namespace tagtruth::firmware

#!/usr/bin/env python3
"""Checks the documentation's links: every relative link in README.md and docs/*.md names
a file that exists and, when it has one, an anchor that is a heading of that file
(GitHub's anchor rules: lower case, punctuation dropped, spaces to hyphens, -1, -2 ... for
repeated headings). Code blocks are skipped. Exit status 1 when a link is broken.

    python3 docs/check_links.py
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def anchor(heading):
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return text.replace(' ', '-')


def anchors(path):
    found, fence, seen = set(), False, {}
    for line in path.read_text().split('\n'):
        if line.startswith('```'):
            fence = not fence
        m = None if fence else re.match(r'^#{1,6} (.*)$', line)
        if m:
            a = anchor(m.group(1))
            n = seen.get(a, 0)
            seen[a] = n + 1
            found.add(a if n == 0 else f'{a}-{n}')
    return found


def main():
    pages = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
    broken = 0
    for page in pages:
        text = re.sub(r'```.*?```', '', page.read_text(), flags=re.S)
        for m in re.finditer(r'\]\(([^)\s]+)\)', text):
            link = m.group(1)
            if re.match(r'[a-z]+:', link):
                continue  # http:, https:, mailto:
            name, _, frag = link.partition('#')
            target = (page.parent / name) if name else page
            where = page.relative_to(ROOT)
            if not target.exists():
                print(f'{where}: {link}: no such file')
                broken += 1
            elif frag and target.suffix == '.md' and frag not in anchors(target):
                print(f'{where}: {link}: no such heading')
                broken += 1
    print(f'{len(pages)} pages, {broken} broken links')
    return 1 if broken else 0


if __name__ == '__main__':
    sys.exit(main())

#!/bin/bash
# kiln build --report DIR: the nightly's page. A first build bakes a, b and c; then the crate
# prefab (in a and b) changes and b's bake fails (-k): the page must list a as baked with the
# reason and the prefab named, b as failed with its error, c as up to date with its key, each
# with its resolution picture and a lit thumbnail (b, failed, has no outputs, so none) that are
# real PNGs beside the page, a summary
# with those counts, no script and nothing fetched from elsewhere; the pictures of the first
# page are gone. The page is parsed here (python's html.parser: every tag closed, the rows) and,
# where Debian's chromium is installed, opened in headless Chromium: the DOM it built holds the
# rows, and it draws a screenshot of it.
. "$(dirname "$0")/lib.sh"
make_world
# the page where a nightly may put it: a folder name with a space and a non-ASCII letter
REP="night ly/rép"
build_ok --report "$REP" world.wad.json
[ -f "$REP/index.html" ] || fail "no $REP/index.html"
check_page()
{
	python3 - "$REP" "$@" <<'PY'
import html.parser, os, re, struct, sys
rep, want = sys.argv[1], dict(a.split("=", 1) for a in sys.argv[2:])
text = open(os.path.join(rep, "index.html"), encoding="utf-8").read()
VOID = {"meta", "img", "br", "hr", "link", "input"}
class P(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.rows, self.row, self.cell, self.imgs, self.errors = [], {}, None, None, [], []
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script":
            self.errors.append("a script")
        for k in ("src", "href"):
            if k in a and re.match(r"^[a-z]+:", a[k]):
                self.errors.append("fetches %s" % a[k])
        if tag not in VOID:
            self.stack.append(tag)
        if tag == "tr" and "id" in a:
            self.row = self.rows.setdefault(a["id"], {"class": a.get("class"), "cells": {}, "imgs": []})
        if tag == "td" and self.row is not None:
            self.cell = a.get("class")
            self.row["cells"][self.cell] = ""
        if tag == "img":
            self.imgs.append(a)
            if self.row is not None:
                self.row["imgs"].append(a["src"])
    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append("</%s> closes <%s>" % (tag, self.stack[-1] if self.stack else "nothing"))
        else:
            self.stack.pop()
        if tag == "tr":
            self.row = None
        if tag == "td":
            self.cell = None
    def handle_data(self, d):
        if self.row is not None and self.cell:
            self.row["cells"][self.cell] += d
p = P()
p.feed(text)
p.close()
errs = p.errors + (["unclosed %s" % p.stack] if p.stack else [])
if not text.startswith("<!DOCTYPE html>"):
    errs.append("no doctype")
for vol, status in want.items():
    if vol == "summary":
        for part in status.split(","):
            if part not in text:
                errs.append("summary lacks %r" % part)
        continue
    r = p.rows.get(vol)
    if not r:
        errs.append("no row for %s" % vol)
        continue
    st = r["cells"].get("status", "").strip()
    if st != status:
        errs.append("%s: status %r, want %r" % (vol, st, status))
    if not re.search(r"\b[0-9a-f]{16}\b", r["cells"].get("key", "")):
        errs.append("%s: no key" % vol)
    # a failed volume has no outputs (kiln removes what its key no longer makes): no pictures
    npics = 0 if status == "failed" else 2
    if len(r["imgs"]) != npics:
        errs.append("%s: %d pictures, want %d" % (vol, len(r["imgs"]), npics))
if len(p.rows) != 3:
    errs.append("%d rows, want 3" % len(p.rows))
for a in p.imgs:
    f = os.path.join(rep, a["src"])
    try:
        b = open(f, "rb").read(24)
    except OSError:
        errs.append("picture %s missing" % a["src"])
        continue
    if b[:8] != b"\x89PNG\r\n\x1a\n":
        errs.append("%s is not a PNG" % a["src"])
        continue
    w, h = struct.unpack(">II", b[16:24])
    if "width" in a and (int(a["width"]), int(a["height"])) != (w, h):
        errs.append("%s is %dx%d, the page says %sx%s" % (a["src"], w, h, a["width"], a["height"]))
# what the rows say besides their status: a failed row its error, the edit the prefab
if want.get("w/b") == "failed" and "injected failure" not in p.rows["w/b"]["cells"].get("why", ""):
    errs.append("w/b: the error is not on the page: %r" % p.rows["w/b"]["cells"].get("why"))
if os.environ.get("WANT_CRATE") and "prefabs/crate.gltf#crate" not in p.rows["w/a"]["cells"].get("why", ""):
    errs.append("w/a: what changed does not name the prefab: %r" % p.rows["w/a"]["cells"].get("why"))
dirs = [d for d in os.listdir(rep) if d.startswith("img-")]
if len(dirs) != 1:
    errs.append("picture folders %s, want the page's one" % dirs)
if errs:
    print("\n".join(errs), file=sys.stderr)
    sys.exit(1)
PY
}
check_page w/a=baked w/b=baked w/c=baked "summary=3 volumes,3 baked,0 failed" ||
	fail "the first page is not what the build did"
# an edit: a and b rebuild, b fails (-k), c stays
gltf box prefabs/crate.gltf --size 0.8 --color 0.1 0.9 0.2 --name crate
KILN_TEST_FAIL=w/b build_fail 1 -k --report "$REP" world.wad.json
WANT_CRATE=1 check_page w/a=baked w/b=failed "w/c=up to date" \
	"summary=1 up to date,0 cached,1 baked,1 failed,exit 1" || fail "the second page is not what the build did"
grep -q 'key changed' "$REP/index.html" || fail "the reason a and b rebuilt is not on the page"
# Chromium, where installed: the page as a browser builds and draws it
if command -v chromium > /dev/null; then
	flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
		--disable-component-update --disable-sync --user-data-dir="$TMP/chromium")
	url=$(python3 -c 'import pathlib, sys; print(pathlib.Path(sys.argv[1]).as_uri())' "$TMP/$REP/index.html")
	timeout 120 chromium "${flags[@]}" --dump-dom "$url" > dom.html 2> chromium.log ||
		{ tail -5 chromium.log >&2; fail "chromium could not open the page"; }
	for r in 'class="baked" id="w/a"' 'class="failed" id="w/b"' 'class="uptodate" id="w/c"'; do
		grep -q "<tr $r>" dom.html || fail "chromium's DOM has no <tr $r>"
	done
	timeout 120 chromium "${flags[@]}" --window-size=1200,800 --screenshot="$TMP/shot.png" \
		"$url" > /dev/null 2>> chromium.log || fail "chromium could not draw the page"
	python3 - "$TMP/shot.png" <<'PY' || fail "chromium's screenshot is not the page"
import struct, sys, zlib
b = open(sys.argv[1], "rb").read()
assert b[:8] == b"\x89PNG\r\n\x1a\n"
w, h = struct.unpack(">II", b[16:24])
assert (w, h) == (1200, 800), (w, h)
PY
else
	echo "skip: chromium is not installed (Debian's chromium): the page was checked with html.parser only" >&2
fi
echo ok

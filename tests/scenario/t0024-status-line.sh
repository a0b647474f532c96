#!/bin/bash
# The build's progress (docs/build.md, Output): on a terminal one status line, redrawn in place
# with \r and \033[K only, cut to the terminal's width, a line of its own for each finished
# volume above it, and nothing of it left when the build ends; not on a terminal plain lines
# with the whole build's time left after each finished volume; with --json a build_left on
# every progress and finished event (the schema checks them at the end), 0 on the last one.
# Asserts the structure of what is written, never how long anything took.
. "$(dirname "$0")/lib.sh"
make_world
add_blended_pair
ALL="w/a w/b w/c w/hi w/lo"

# a terminal 48 columns wide: kiln build -j 2 under a pseudo-terminal, its bytes as written
# (no \n -> \r\n translation), stdin, stdout and stderr the terminal
python3 - "$KILN_BIN" > tty.raw <<'PY' || fail "kiln build under a pseudo-terminal failed"
import fcntl, os, struct, subprocess, sys, termios
master, slave = os.openpty()
fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 48, 0, 0))
attr = termios.tcgetattr(slave)
attr[1] &= ~termios.OPOST  # output as written: no \n -> \r\n
termios.tcsetattr(slave, termios.TCSANOW, attr)
p = subprocess.Popen([sys.argv[1], "build", "-j", "2", "world.wad.json"], stdin=slave, stdout=slave,
                     stderr=slave, close_fds=True)
os.close(slave)
out = b""
while True:
    try:
        chunk = os.read(master, 65536)
    except OSError:  # EIO: the terminal's last writer is gone
        break
    if not chunk:
        break
    out += chunk
rc = p.wait()
sys.stdout.buffer.write(out)
sys.exit(rc)
PY

python3 - tty.raw 48 $ALL <<'PY' || fail "the terminal output is not as it should be (above; tty.raw)"
import re, sys
raw = open(sys.argv[1], "rb").read().decode()
cols, vols = int(sys.argv[2]), sys.argv[3:]
bad = []
# only \r, \n and ESC [ K: no other escape sequence, no other control character
if raw.count("\033") != raw.count("\033[K"):
    bad.append("an escape sequence other than \\033[K: %r" % sorted(set(re.findall(r"\033.{0,3}", raw))))
ctl = sorted(set(c for c in raw if ord(c) < 32 and c not in "\r\n\033"))
if ctl:
    bad.append("control characters %r" % ctl)
# every return to the line's start clears it: an in-place redraw
if raw.count("\r") != raw.count("\r\033[K"):
    bad.append("a \\r not followed by \\033[K")
# a terminal: each line as it is when the cursor leaves it (\n: kept; \r: overwritten)
lines, status, cur, col, i = [], [], "", 0, 0
while i < len(raw):
    c = raw[i]
    if raw.startswith("\033[K", i):
        cur = cur[:col]
        i += 3
        continue
    if c == "\r":
        if cur:
            status.append(cur)
        col = 0
    elif c == "\n":
        lines.append(cur)
        cur, col = "", 0
    else:
        cur = cur[:col] + c + cur[col + 1:]
        col += 1
    i += 1
if cur:
    bad.append("the build ended with a line still showing: %r" % cur)
if not status:
    bad.append("no status line was drawn")
one = re.compile(r"\[\d+/5\] bake w/\w+(  (surfels|direct|bounce \d+|resolve) \d+/\d+)?$")
many = re.compile(r"\[\d+/5 done, \d+ running\] \w+ \d+%(, \w+ \d+%)*$")
head = re.compile(r"\[\d+/5( done, \d+ running\]|\] bake )")
timed = 0
for s in status:
    if len(s) > cols - 1:
        bad.append("status line of %d columns on a %d-column terminal: %r" % (len(s), cols, s))
    body = re.sub(r"  ~\d+ s left$", "", s)
    timed += body != s
    cut = body.endswith("...") and len(s) == cols - 1 and head.match(body)
    if not (one.match(body) or many.match(body) or cut):
        bad.append("not a status line: %r" % s)
if status and not timed:
    bad.append("no status line says the build's time left")
# one line of its own for each finished volume, no status left glued to any line, and the
# summary last
done = [l for l in lines if re.match(r"\[\d+/5\] baked ", l)]
for v in vols:
    n = sum(1 for l in done if re.match(r"\[\d+/5\] baked %s \([0-9.]+ s\)$" % re.escape(v), l))
    if n != 1:
        bad.append("%d lines for %s finished" % (n, v))
for l in lines:
    if "running]" in l or "] bake " in l or "s left" in l:
        bad.append("a status line was kept: %r" % l)
if not lines or not lines[-1].startswith("kiln: 5 volumes: 0 up to date, 0 cached, 5 baked, 0 failed"):
    bad.append("the last line is not the summary: %r" % (lines[-1:] or ""))
print("%d status lines drawn (%d with the time left), %d lines kept" % (len(status), timed, len(lines)))
for b in bad:
    print("FAIL:", b)
sys.exit(1 if bad else 0)
PY

# not a terminal (a CI log): plain lines, the build's time left on each finished volume's but
# the last
kiln clean --cache > /dev/null
kiln build -j 2 world.wad.json 2> plain.err || { cat plain.err >&2; fail "plain build exited $?"; }
! grep -q $'[\033\r]' plain.err || fail "escape codes or returns in a non-terminal log"
n=$(grep -c '^\[[0-9]/5\] baked w/[a-z]* ([0-9.]* s); build ~[0-9]* s left$' plain.err) || true
[ "$n" = 4 ] || fail "$n finished lines with the build's time left, expected 4: $(grep baked plain.err)"
n=$(grep -c '^\[[0-9]/5\] baked w/[a-z]* ([0-9.]* s)$' plain.err) || true
[ "$n" = 1 ] || fail "$n finished lines without the build's time left, expected 1 (the last): $(grep baked plain.err)"
[ "$(grep baked plain.err | tail -1 | grep -c 'left$')" = 0 ] || fail "the last finished line says time left"

# --json: build_left on every progress and finished event, never under the volume's own time
# left one at a time, 0 when the last volume has finished
kiln clean --cache > /dev/null
build_ok world.wad.json
python3 - "$EVENTS" <<'PY' || fail "build_left in the --json events"
import json, sys
ev = [json.loads(l) for l in open(sys.argv[1])]
prog = [e for e in ev if e["event"] == "progress"]
fin = [e for e in ev if e["event"] == "finished"]
assert prog and all("build_left" in e for e in prog), "a progress event without build_left"
assert all("build_left" in e for e in fin), "a finished event without build_left"
# one at a time: the build has at least what its running volume has left (3 decimals)
assert all(e["build_left"] + 0.002 >= e.get("left", 0) for e in prog), \
    [(e["volume"], e["stage"], e["left"], e["build_left"]) for e in prog if e["build_left"] + 0.002 < e.get("left", 0)]
assert fin[-1]["build_left"] == 0, fin[-1]
assert all(e["build_left"] > 0 for e in fin[:-1]), [e["build_left"] for e in fin]
print("%d progress and %d finished events carry build_left" % (len(prog), len(fin)))
PY
echo ok

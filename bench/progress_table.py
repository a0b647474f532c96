#!/usr/bin/env python3
"""progress_table.py EVENTS.json: from kiln build --json events (every progress report:
KILN_TEST_PROGRESS=all), a markdown table of the time left the estimates said at 10%, 25% and
50% of each volume's bake and of the whole build, beside the time it really had left, and
est/actual. A volume's estimate is its events' `left` (kp_bake_eta, pipeline/bake/progress.h),
the build's is `build_left` (pipeline/build/eta.h); the time is the first report at or past that
share of the actual time (a volume's from its `started` to its `finished`, the build's from the
command's start to its `done`). "-": no estimate yet at that point."""
import json
import sys

SHARES = (0.10, 0.25, 0.50)


def cell(est, actual):
    if est is None:
        return "-"
    return "%.1f / %.1f (%.2f)" % (est, actual, est / actual if actual > 0 else float("nan"))


def main():
    ev = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
    done = next(e for e in ev if e["event"] == "done")
    started = {e["volume"]: e["time"] for e in ev if e["event"] == "started"}
    finished = {e["volume"]: e["time"] for e in ev if e["event"] == "finished"}
    prog = [e for e in ev if e["event"] == "progress"]
    rows, worst = [], {s: 1.0 for s in SHARES}
    for vol in sorted(finished, key=lambda v: started[v]):
        t0, t1 = started[vol], finished[vol]
        mine = [e for e in prog if e["volume"] == vol]
        cells = []
        for s in SHARES:
            at = t0 + s * (t1 - t0)
            e = next((e for e in mine if e["time"] >= at), None)
            if e is None or "left" not in e:
                cells.append("-")
                continue
            actual = t1 - e["time"]
            cells.append(cell(e["left"], actual))
            r = e["left"] / actual if actual > 0 else 1
            worst[s] = max(worst[s], r, 1 / r if r > 0 else float("inf"))
        rows.append((vol, "%.1f" % (t1 - t0), cells))
    total = done["time"]
    cells = []
    for s in SHARES:
        e = next((e for e in prog if e["time"] >= s * total and "build_left" in e), None)
        if e is None:
            cells.append("-")
            continue
        actual = total - e["time"]
        cells.append(cell(e["build_left"], actual))
        r = e["build_left"] / actual if actual > 0 else 1
        worst[s] = max(worst[s], r, 1 / r if r > 0 else float("inf"))
    rows.append(("whole build", "%.1f" % total, cells))
    print("| target | actual s | " + " | ".join("at %d%%: left est / actual (ratio)" % (100 * s)
                                                for s in SHARES) + " |")
    print("|---|---|" + "---|" * len(SHARES))
    for vol, t, c in rows:
        print("| %s | %s | %s |" % (vol, t, " | ".join(c)))
    print("worst ratio either way: " + ", ".join("at %d%% %.2f" % (100 * s, worst[s]) for s in SHARES))


main()

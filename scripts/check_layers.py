#!/usr/bin/env python3
"""check_layers.py - kiln's include rules, run by the build before anything compiles.

    python3 scripts/check_layers.py [ROOT]      # exit 0, or 1 with one line per broken rule

The layers, lowest first (pipeline/README.md says what each is):

    formats < pipeline/common < pipeline/world < pipeline/bake < pipeline/volume
            < pipeline/view < pipeline/build < cmd

A file may include (with "...") only files of its own layer or of a lower one, written from
the repository root ("pipeline/bake/surfel.h", never "../surfel.h"), and they must exist.
Inside pipeline/bake, the backends are behind one stage interface: pipeline/bake/cpu/ and
pipeline/bake/vulkan/ may include pipeline/bake/, but neither includes the other and nothing
else in pipeline/bake/ includes either. Above pipeline/bake, anything may name a backend (the
build picks one). The Vulkan backend's generated SPIR-V headers ("spv_*.h", from the build
directory) are the one exception to "must exist".

Standard library only.
"""

import os
import re
import sys

LAYERS = ["formats", "pipeline/common", "pipeline/world", "pipeline/bake", "pipeline/volume",
          "pipeline/view", "pipeline/build", "cmd"]
BACKENDS = ["pipeline/bake/cpu", "pipeline/bake/vulkan"]
SOURCE_EXT = (".c", ".h", ".cpp")
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def layer_of(path):
    """Index of the layer path lies in, or None."""
    best = None
    for i, l in enumerate(LAYERS):
        if path == l or path.startswith(l + "/"):
            best = i
    return best


def backend_of(path):
    for b in BACKENDS:
        if path.startswith(b + "/"):
            return b
    return None


def check_file(root, rel, text):
    """The broken rules of one file, as messages."""
    out = []
    me = layer_of(rel)
    if me is None:
        return out
    for m in INCLUDE.finditer(text):
        inc = m.group(1)
        line = text.count("\n", 0, m.start()) + 1
        where = f"{rel}:{line}"
        if rel.startswith("pipeline/bake/vulkan/") and re.fullmatch(r"spv_[a-z_0-9]+\.h", inc):
            continue
        if inc.startswith("../") or inc.startswith("./") or "/../" in inc:
            out.append(f'{where}: "{inc}": include from the repository root, not relative')
            continue
        if not os.path.isfile(os.path.join(root, inc)):
            out.append(f'{where}: "{inc}": no such file under the repository root (a same-folder '
                       f'include is written from the root too)')
            continue
        theirs = layer_of(inc)
        if theirs is None:
            out.append(f'{where}: "{inc}": not in a layer ({", ".join(LAYERS)})')
            continue
        if theirs > me:
            out.append(f'{where}: "{inc}": {LAYERS[me]} may not include {LAYERS[theirs]} '
                       f'(layers, lowest first: {" < ".join(LAYERS)})')
            continue
        mine_b, their_b = backend_of(rel), backend_of(inc)
        if their_b and me == LAYERS.index("pipeline/bake") and mine_b != their_b:
            what = f"the {mine_b.split('/')[-1]} backend" if mine_b else "the bake's stages"
            out.append(f'{where}: "{inc}": {what} may not include {their_b}/ (backends sit '
                       f'behind pipeline/bake/bake.h)')
    return out


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else
                           os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    problems = []
    count = 0
    for top in ("formats", "pipeline", "cmd"):
        for d, _, files in os.walk(os.path.join(root, top)):
            for f in sorted(files):
                if not f.endswith(SOURCE_EXT):
                    continue
                p = os.path.join(d, f)
                rel = os.path.relpath(p, root).replace(os.sep, "/")
                with open(p, encoding="utf-8") as fh:
                    problems += check_file(root, rel, fh.read())
                count += 1
    for msg in problems:
        print(msg, file=sys.stderr)
    if problems:
        print(f"check_layers: {len(problems)} broken include rule(s) in {count} files "
              f"(scripts/check_layers.py says the rules)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

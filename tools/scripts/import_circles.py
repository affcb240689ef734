#!/usr/bin/env python3
"""Circles of imports between the files of one module (STYLE rule 1: a module's files form
a line, not a circle).

    python3 tools/scripts/import_circles.py [ROOT] [--check]

For each crate's `src/`, every non-test file is a node named by its module path
(`cut::planner`, `cut::volume::cutter`; a `mod.rs` is its folder). An arrow a → b is a path in
a's non-test code that names b's module below a shared parent: `crate::cut::planner::…`,
`super::planner::…`, `self::x::…`. Paths that stop at a parent (an item a `mod.rs` defines or
re-exports) are not arrows. Prints each circle (a strongly connected set of two or more files)
and their count; with `--check` (`.ci/run`'s `house` stage), exits 1 if there is any.
"""

import os
import re
import sys

CRATES = ["core", "ipc", "haptic-loop", "measure", "tools"]
PATH = re.compile(r"\b(crate|super|self)((?:::[a-z_][a-z0-9_]*)+)")


def module_files(src):
    mods = {}
    for dp, _, fn in os.walk(src):
        for f in fn:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(dp, f), src)
            parts = rel[:-3].split(os.sep)
            if parts[-1] in ("mod", "lib", "main"):
                parts = parts[:-1]
            name = parts[-1] if parts else ""
            if "tests" in parts or name == "tests" or name.endswith("_tests") or name == "test_data":
                continue
            mods[tuple(parts)] = os.path.join(src, rel)
    return mods


def code(text):
    out = []
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("#[cfg(test)]") or line.startswith("#[cfg(all(test"):
            nxt = lines[i + 1] if i + 1 < len(lines) else ""
            if nxt.rstrip().endswith(";"):
                continue
            break
        out.append(line.split("//")[0])
    return "\n".join(out)


def arrows(mods, me, text):
    is_dir = os.path.basename(mods[me]) == "mod.rs"
    here = me if is_dir else me[:-1]  # the module `self`/`super` are relative to
    out = set()
    for m in PATH.finditer(text):
        head, rest = m.group(1), m.group(2).split("::")[1:]
        if head == "crate":
            base = ()
        elif head == "self":
            base = me
        else:
            base = me[:-1]
        # a chain of `super::super::…`
        while rest and rest[0] == "super":
            base, rest = base[:-1], rest[1:]
        path = base + tuple(rest)
        # the longest prefix that is a module file
        for k in range(len(path), 0, -1):
            target = path[:k]
            if target in mods:
                break
        else:
            continue
        if target == me or len(target) < 1:
            continue
        # only files below a shared parent, neither being the other's ancestor
        if target == me[: len(target)] or me == target[: len(me)]:
            continue
        if target[0] != me[0]:
            continue  # another top module: layers.rs checks those arrows
        out.add(target)
    return out


def sccs(graph):
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    root = args[0] if args else "."
    total = 0
    for crate in CRATES:
        src = os.path.join(root, crate, "src")
        if not os.path.isdir(src):
            continue
        mods = module_files(src)
        graph = {}
        for me, path in mods.items():
            if not me:
                continue
            graph[me] = arrows(mods, me, code(open(path, encoding="utf-8").read()))
        for comp in sccs(graph):
            total += 1
            print(f"{crate}: " + " ↔ ".join("::".join(c) for c in comp))
    print(f"circles: {total}")
    if "--check" in sys.argv and total:
        sys.exit(1)


if __name__ == "__main__":
    main()

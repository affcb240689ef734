#!/usr/bin/env python3
"""The layout numbers of STYLE rule 1, measured on the workspace's own Rust code.

    python3 tools/scripts/house_metrics.py [ROOT] [--list] [--check]

Counts, for every `.rs` file of the workspace crates (not `vendor/`, not `target/`):
non-test code lines (non-blank, not a comment; test files, `tests/` folders, and everything
from a top-level `#[cfg(test)]` block on are test code), and the length of every non-test
function (its lines from `fn` to the closing brace, blank and comment lines excluded).
Prints the files over 600 non-test lines, the function-length median and 90th percentile,
and the functions over 60 and 100 lines; `--list` names those functions. `--check` (`.ci/run`'s
`house` stage) exits 1 when a file is over 600 lines, the 90th percentile is over 30, or a
function is over 60 lines without a comment on the line above its `fn` (or its attributes)
saying why it reads better whole.
"""

import os
import re
import sys

CRATES = ["core", "ipc", "haptic-loop", "measure", "tools", "benches", "tests"]
FN = re.compile(r"^(\s*)(pub(\([^)]*\))?\s+)?(const\s+)?(unsafe\s+)?(extern\s+\"C\"\s+)?fn\s+(\w+)")


def is_test_path(rel):
    parts = rel.split(os.sep)
    name = parts[-1]
    return (
        "tests" in parts[1:]
        or name == "tests.rs"
        or name.endswith("_tests.rs")
        or name == "test_data.rs"
        or parts[0] in ("tests", "benches")
        or (len(parts) > 1 and parts[1] in ("tests", "benches", "examples"))
    )


def code_part(lines):
    """Lines up to the first top-level `#[cfg(test)]` item that opens a block."""
    for i, line in enumerate(lines):
        if line.startswith("#[cfg(test)]") or line.startswith("#[cfg(all(test"):
            nxt = lines[i + 1] if i + 1 < len(lines) else ""
            if nxt.rstrip().endswith(";"):
                continue
            return lines[:i]
    return lines


def is_code(line):
    s = line.strip()
    return bool(s) and not s.startswith("//")


def functions(lines, rel):
    out = []
    i = 0
    while i < len(lines):
        m = FN.match(lines[i])
        if not m or lines[i].strip().startswith("//"):
            i += 1
            continue
        indent = m.group(1)
        # A declaration without a body (trait method) ends with `;` before any `{`.
        j = i
        while j < len(lines) and "{" not in lines[j] and not lines[j].rstrip().endswith(";"):
            j += 1
        if j >= len(lines) or "{" not in lines[j]:
            i = j + 1
            continue
        k = j
        closing = indent + "}"
        if not lines[j].rstrip().endswith("}") or lines[j].count("{") != lines[j].count("}"):
            k = j + 1
            while k < len(lines) and lines[k].rstrip() != closing:
                k += 1
        n = sum(1 for x in lines[i : k + 1] if is_code(x))
        out.append((n, f"{rel}:{i + 1} {m.group(7)}", justified(lines, i)))
        i += 1  # nested functions are counted too
    return out


def justified(lines, i):
    """Whether the comments right above line `i` (past its attributes) say the function
    reads better whole."""
    j = i - 1
    while j >= 0 and lines[j].strip().startswith("#["):
        j -= 1
    text = []
    while j >= 0 and lines[j].strip().startswith("//"):
        text.append(lines[j])
        j -= 1
    return "whole" in " ".join(text)


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    root = args[0] if args else "."
    files, fns = [], []
    for crate in CRATES:
        for dp, _, fn in os.walk(os.path.join(root, crate)):
            if "target" in dp.split(os.sep):
                continue
            for f in fn:
                if not f.endswith(".rs"):
                    continue
                p = os.path.join(dp, f)
                rel = os.path.relpath(p, root)
                if is_test_path(rel):
                    continue
                lines = code_part(open(p, encoding="utf-8").read().split("\n"))
                files.append((sum(1 for x in lines if is_code(x)), rel))
                fns += functions(lines, rel)
    big = sorted([f for f in files if f[0] > 600], reverse=True)
    lens = sorted(n for n, _, _ in fns)
    pct = lambda q: lens[min(len(lens) - 1, int(q * len(lens)))]
    print(f"files: {len(files)}; over 600 non-test lines: {len(big)}")
    for n, rel in big:
        print(f"  {n:5} {rel}")
    print(f"functions: {len(lens)}; median {pct(0.5)}, p90 {pct(0.9)} lines")
    print(f"over 60 lines: {sum(n > 60 for n in lens)}; over 100: {sum(n > 100 for n in lens)}")
    if "--list" in sys.argv:
        for n, name, why in sorted(fns, reverse=True):
            if n > 60:
                print(f"  {n:4} {name}" + ("  (kept whole, with a comment)" if why else ""))
    if "--check" in sys.argv:
        bad = [f"{name} is {n} lines" for n, name, why in fns if n > 60 and not why]
        bad += [f"{rel} has {n} non-test lines" for n, rel in big]
        if pct(0.9) > 30:
            bad.append(f"the function-length p90 is {pct(0.9)} lines")
        for b in bad:
            print(f"house: {b} (STYLE rule 1: files <= 600, p90 <= 30, > 60 only with a comment why)")
        if bad:
            sys.exit(1)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Keep and compare the medians of the regression bench (benches/benches/regression.rs).

    cargo bench -p incise-benches --bench regression -- --warm-up-time 1 --measurement-time 2
    python3 benches/baseline/baseline.py compare [--threshold 1.25] [--target DIR]
    python3 benches/baseline/baseline.py save    [--note TEXT]     [--target DIR]

`save` reads criterion's latest estimates (target/criterion/regression/*/new/estimates.json)
and writes benches/baseline/regression.json. `compare` prints, per bench, the stored and the
new median, their ratio, and the ratio divided by the triad's ratio (a machine that is only
slower or busier shows a slower triad too); it exits 1 when a normalised ratio exceeds the
threshold, 2 when estimates are missing.
"""
import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BASELINE = os.path.join(HERE, "regression.json")
TRIAD = "triad_192MiB_1t"


def read_estimates(target):
    group = os.path.join(target, "criterion", "regression")
    out = {}
    if not os.path.isdir(group):
        return out
    for name in sorted(os.listdir(group)):
        p = os.path.join(group, name, "new", "estimates.json")
        if os.path.isfile(p):
            with open(p) as f:
                e = json.load(f)
            out[name] = {
                "median_ns": e["median"]["point_estimate"],
                "median_ci_ns": [e["median"]["confidence_interval"]["lower_bound"],
                                 e["median"]["confidence_interval"]["upper_bound"]],
            }
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["save", "compare"])
    ap.add_argument("--target", default=os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")))
    ap.add_argument("--threshold", type=float, default=1.25)
    ap.add_argument("--note", default="")
    a = ap.parse_args()
    now = read_estimates(a.target)
    if not now:
        print(f"no estimates under {a.target}/criterion/regression: run the bench first", file=sys.stderr)
        return 2
    if a.mode == "save":
        try:
            commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True,
                                    text=True).stdout.strip()
        except OSError:
            commit = ""
        doc = {
            "saved_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "commit": commit,
            "note": a.note,
            "benches": now,
        }
        with open(BASELINE, "w") as f:
            json.dump(doc, f, indent=2, sort_keys=True)
            f.write("\n")
        print(f"wrote {BASELINE} ({len(now)} benches)")
        return 0
    with open(BASELINE) as f:
        base = json.load(f)["benches"]
    tri = 1.0
    if TRIAD in base and TRIAD in now:
        tri = now[TRIAD]["median_ns"] / base[TRIAD]["median_ns"]
    print(f"triad ratio (now / baseline): {tri:.3f}")
    print(f"{'bench':44} {'baseline':>12} {'now':>12} {'ratio':>7} {'/triad':>7}")
    worst = 0.0
    missing = False
    for name in sorted(set(base) | set(now)):
        if name not in base or name not in now:
            print(f"{name:44} {'missing in ' + ('baseline' if name not in base else 'this run'):>40}")
            missing = missing or name not in now
            continue
        b, n = base[name]["median_ns"], now[name]["median_ns"]
        r = n / b
        rn = r / tri if name != TRIAD else r
        if name != TRIAD:
            worst = max(worst, rn)
        flag = "  <-- slower" if rn > a.threshold else ""
        print(f"{name:44} {fmt(b):>12} {fmt(n):>12} {r:7.3f} {rn:7.3f}{flag}")
    if missing:
        return 2
    return 1 if worst > a.threshold else 0


def fmt(ns):
    for unit, s in (("s", 1e9), ("ms", 1e6), ("us", 1e3)):
        if ns >= s:
            return f"{ns / s:.3f} {unit}"
    return f"{ns:.0f} ns"


if __name__ == "__main__":
    sys.exit(main())

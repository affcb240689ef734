#!/usr/bin/env bash
# Runs every bundled stroke with the given `incise` binary and prints, per run, the cut
# counts and the SHA-256 of the meshes it wrote: two binaries (before and after a change)
# behave the same when their outputs are identical.
#   tools/scripts/bundled_strokes.sh ./target/release/incise /tmp/strokes-after
set -euo pipefail
bin=$(realpath "$1"); out=$2
cd "$(dirname "$0")/../.."
mkdir -p "$out"
row() { # name json
    python3 - "$1" "$2" "$3" <<'PY'
import json, sys, hashlib, pathlib
name, js, outdir = sys.argv[1:]
v = json.load(open(js))
t = v.get("totals", v)
d = pathlib.Path(outdir)
pattern = "*" if d.name.startswith("run_") else name + ".*"
meshes = sorted(p for p in d.glob(pattern) if p.suffix in (".obj", ".vtu"))
h = hashlib.sha256(b"".join(p.read_bytes() for p in meshes)).hexdigest()[:16]
cut = t.get("primitives_cut", t.get("tets_cut"))
created = t.get("primitives_created", t.get("tets_created"))
print(f"{name:18} cut {cut!s:>6} created {created!s:>6} nodes {t.get('nodes_created')!s:>6} meshes {h}")
PY
}
"$bin" cut --mesh data/sheet_100mm.obj --tool scalpel --path data/strokes/sheet_scalpel.csv --json "$out/sheet.json" --out "$out/sheet.obj" >/dev/null 2>&1
row sheet "$out/sheet.json" "$out"
"$bin" cut --mesh data/liver_cgal_surface.obj --tool scalpel --path data/strokes/liver_scalpel.csv --epsilon 0.05 --json "$out/liver.json" --out "$out/liver.obj" >/dev/null 2>&1
row liver "$out/liver.json" "$out"
"$bin" cut --kind volume --mesh data/liver_tet_25k.msh --path data/strokes/liver_tet_scalpel.csv --blade-length 120 --json "$out/liver_tet.json" --out "$out/liver_tet.vtu" >/dev/null 2>&1
row liver_tet "$out/liver_tet.json" "$out"
for spec in "scissors scissors=data/strokes/scissors_snip.csv" "loop loop=data/strokes/loop_close.csv" \
            "demo 0=data/strokes/demo_scalpel.csv" "liver_scissors scissors=data/strokes/liver_scissors_edge.csv" \
            "liver_loop loop=data/strokes/liver_loop_tip.csv" "liver_volume scalpel=data/strokes/liver_volume_scalpel.csv"; do
    set -- $spec
    "$bin" run "data/scenes/$1.toml" --path "$2" --out "$out/run_$1" --json "$out/run_$1.json" >/dev/null 2>&1
    row "run_$1" "$out/run_$1.json" "$out/run_$1"
done
"$bin" run data/scenes/two_hands.toml --path left=data/strokes/left_scalpel.csv --path right=data/strokes/right_scalpel.csv --out "$out/run_two_hands" --json "$out/run_two_hands.json" >/dev/null 2>&1
row run_two_hands "$out/run_two_hands.json" "$out/run_two_hands"

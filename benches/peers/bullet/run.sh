#!/bin/sh
# Bullet's soft bodies beside incise on the same tet mesh, in one run.
#
#   benches/peers/bullet/run.sh [MESH_BASENAME] [STEPS]
#
# MESH_BASENAME: a TetGen pair MESH.node/MESH.ele that incise also reads (default
# data/liver_tet_25k). Needs Debian's libbullet-dev (apt-get install libbullet-dev) and
# a release build of incise (cargo build --release -p incise-tools). Builds
# soft_tet.cpp with g++ -O2 into target/peers/, runs it, then
# `incise stress --scaling --mesh MESH.node --thread-counts 1`, and prints both step
# times and their ratio. Both are single-threaded here.
set -eu
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
MESH=${1:-$ROOT/data/liver_tet_25k}
STEPS=${2:-50}
OUT=$ROOT/target/peers
mkdir -p "$OUT"
g++ -O2 -std=c++17 -I/usr/include/bullet "$ROOT/benches/peers/bullet/soft_tet.cpp" -o "$OUT/soft_tet" \
    -lBulletSoftBody -lBulletDynamics -lBulletCollision -lLinearMath
echo "## Bullet $(dpkg-query -W -f='${Version}' libbullet-dev 2>/dev/null || echo '?'), btSoftBody, piterations 1"
"$OUT/soft_tet" "$MESH.node" "$MESH.ele" "$STEPS" 1 | tee "$OUT/bullet.txt"
echo "## incise (semi-implicit Euler), same mesh"
"$ROOT/target/release/incise" stress --scaling --mesh "$MESH.node" --thread-counts 1 --steps "$STEPS" \
    --json "$OUT/incise.json"
python3 - "$OUT/bullet.txt" "$OUT/incise.json" <<'PY'
import json, sys
b = dict(l.split() for l in open(sys.argv[1]) if l.strip())
r = json.load(open(sys.argv[2]))["rows"][0]
bs, inc = float(b["step_median_ms"]), r["dynamics_ms"]
print(f"step: Bullet {bs:.3f} ms, incise dynamics {inc:.3f} ms "
      f"(+ tet-BVH refit {r['refit_ms']:.3f} ms = {inc + r['refit_ms']:.3f} ms); "
      f"Bullet / incise = {bs / inc:.2f} (dynamics), {bs / (inc + r['refit_ms']):.2f} (with refit)")
print(f"Bullet cutLink: {b['links_cut']} links crossing x = mid in {float(b['cut_total_ms']):.1f} ms "
      f"({float(b['cut_per_link_us']):.1f} us per link); step after the cut {float(b['step_after_cut_ms']):.3f} ms")
PY

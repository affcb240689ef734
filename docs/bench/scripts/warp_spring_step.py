"""The issue's reference point, measured on this machine: a semi-implicit mass-spring step
of the bench's 105k-tet block (`tet_block(26)`: 19,683 nodes, 129,194 springs) in NVIDIA
Warp's CPU backend, written as `warp.sim` writes it (one thread per spring with atomic
adds into the node forces, then one thread per node integrating; the force reset is fused
into the integration here, which only favours Warp).

    python3 -m venv /tmp/wenv && /tmp/wenv/bin/pip install warp-lang numpy
    /tmp/wenv/bin/python docs/bench/scripts/warp_spring_step.py [n] [steps]

Prints the median time per step over 7 batches of `steps` steps, and the cost of one
kernel launch (an empty kernel over one element), which is part of every step of two
launches. The block, the springs (the unique edges of the six-tet Freudenthal split:
axis edges, one diagonal per face, one body diagonal per cube), the fixed bottom layer,
the stretched start and the constants are those of `benches/benches/dynamics.rs`.
"""

import sys
import time

import numpy as np
import warp as wp


@wp.kernel
def eval_springs(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    ends: wp.array(dtype=wp.int32, ndim=2),
    rest: wp.array(dtype=float),
    ke: wp.array(dtype=float),
    kd: wp.array(dtype=float),
    f: wp.array(dtype=wp.vec3),
):
    s = wp.tid()
    i = ends[s, 0]
    j = ends[s, 1]
    d = x[j] - x[i]
    l = wp.length(d)
    if l > 0.0:
        dir = d / l
        rel = v[j] - v[i]
        fs = dir * (ke[s] * (l - rest[s]) + kd[s] * wp.dot(rel, dir))
        wp.atomic_add(f, i, fs)
        wp.atomic_sub(f, j, fs)


@wp.kernel
def integrate(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    f: wp.array(dtype=wp.vec3),
    m: wp.array(dtype=float),
    inv_m: wp.array(dtype=float),
    g: wp.vec3,
    dt: float,
):
    n = wp.tid()
    if inv_m[n] > 0.0:
        vn = v[n] + f[n] * (dt * inv_m[n])
        v[n] = vn
        x[n] = x[n] + vn * dt
    f[n] = g * m[n]


@wp.kernel
def empty(a: wp.array(dtype=float)):
    a[wp.tid()] = 0.0


def block(n):
    k, j, i = np.meshgrid(np.arange(n + 1), np.arange(n + 1), np.arange(n + 1), indexing="ij")
    pos = np.stack([i, j, k], axis=-1).reshape(-1, 3).astype(np.float32) / n

    def ident(i, j, k):
        return ((k * (n + 1) + j) * (n + 1) + i).ravel()

    g = np.arange(n + 1)
    c = np.arange(n)
    ends = []
    # Axis edges, one diagonal per face (000→110 and its kind), one body diagonal per cube.
    for di, dj, dk in [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 1, 1)]:
        ri, rj, rk = (c if di else g), (c if dj else g), (c if dk else g)
        kk, jj, ii = np.meshgrid(rk, rj, ri, indexing="ij")
        ends.append(np.stack([ident(ii, jj, kk), ident(ii + di, jj + dj, kk + dk)], axis=1))
    ends = np.concatenate(ends).astype(np.int32)
    return pos, ends


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 26
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    wp.init()
    pos, ends = block(n)
    rest = np.linalg.norm(pos[ends[:, 1]] - pos[ends[:, 0]], axis=1).astype(np.float32)
    nodes, springs = len(pos), len(ends)
    # Uniform mass of a 1000 kg/m³ unit block, fixed bottom layer, stretched start as the bench.
    mass = np.full(nodes, 1000.0 / nodes, dtype=np.float32)
    inv = np.where(pos[:, 2] < 1e-6, 0.0, 1.0 / mass).astype(np.float32)
    start = pos.copy()
    start[:, 2] *= 1.01 + 1e-3 * (np.arange(nodes) % 5)
    dev = "cpu"
    x = wp.array(start, dtype=wp.vec3, device=dev)
    v = wp.zeros(nodes, dtype=wp.vec3, device=dev)
    f = wp.zeros(nodes, dtype=wp.vec3, device=dev)
    m = wp.array(mass, dtype=float, device=dev)
    im = wp.array(inv, dtype=float, device=dev)
    e = wp.array(ends, dtype=wp.int32, device=dev)
    r = wp.array(rest, dtype=float, device=dev)
    ke = wp.full(springs, 1e4, dtype=float, device=dev)
    kd = wp.full(springs, 1.0, dtype=float, device=dev)
    g, dt = wp.vec3(0.0, 0.0, -9.81), 1e-4

    def step():
        wp.launch(eval_springs, dim=springs, inputs=[x, v, e, r, ke, kd, f], device=dev)
        wp.launch(integrate, dim=nodes, inputs=[x, v, f, m, im, g, dt], device=dev)

    def median(fn, reps):
        fn()
        wp.synchronize()
        times = []
        for _ in range(7):
            t = time.perf_counter()
            for _ in range(reps):
                fn()
            wp.synchronize()
            times.append((time.perf_counter() - t) / reps)
        return sorted(times)[3]

    a = wp.zeros(1, dtype=float, device=dev)
    launch = median(lambda: wp.launch(empty, dim=1, inputs=[a], device=dev), 2000)
    per = median(step, steps)
    xs = x.numpy()
    assert np.isfinite(xs).all(), "the block diverged"
    print(
        f"warp {wp.__version__} cpu: tet_block({n}) {nodes} nodes {springs} springs: "
        f"step {per * 1e3:.3f} ms (median of 7 x {steps}); one empty launch {launch * 1e6:.1f} us"
    )


if __name__ == "__main__":
    main()

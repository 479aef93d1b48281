"""1/sqrt(r^2) in the Newtonian pair loop: the divider's sqrt + div against Newton-iteration replacements.

    PYTHONPATH=. python benchmarks/inv_sqrt_micro.py

One Taichi kernel per variant (CPU, 1 thread, f64), the list-sum loop of the tree walk's Newtonian pairs
(512 sources by columns, 48 targets, summed 400 times): ns per pair (best of 5) and the largest difference
of the accelerations from the first variant relative to the largest.  Variants: 0 ``1/sqrt`` (the walk's),
1 f32 ``1/sqrt`` then two f64 Newton steps, 2 f32 ``rsqrt`` then two Newton steps, 3 the f64 bit trick
(0x5fe6eb50c7b537a9) and four Newton steps, 4 the f32 bit trick and four f64 Newton steps.  Every variant's
loop is vectorised (<4 x double>); the question is whether the FMA pipes beat the divider.
"""

import time

import numpy as np
import taichi as ti

ti.init(arch=ti.cpu, default_fp=ti.f64, cpu_max_num_threads=1, log_level=ti.WARN)
NS, NT, REP = 512, 48, 400


@ti.func
def inv_sqrt(r2, v: ti.template()):
    res = 0.0
    if ti.static(v == 0):
        res = 1.0 / ti.sqrt(r2)
    elif ti.static(v == 1):
        y = ti.cast(1.0 / ti.sqrt(ti.cast(r2, ti.f32)), ti.f64)
        y = y * (1.5 - 0.5 * r2 * y * y)
        res = y * (1.5 - 0.5 * r2 * y * y)
    elif ti.static(v == 2):
        y = ti.cast(ti.rsqrt(ti.cast(r2, ti.f32)), ti.f64)
        y = y * (1.5 - 0.5 * r2 * y * y)
        res = y * (1.5 - 0.5 * r2 * y * y)
    elif ti.static(v == 3):
        i = ti.i64(0x5FE6EB50C7B537A9) - (ti.bit_cast(r2, ti.i64) >> 1)
        y = ti.bit_cast(i, ti.f64)
        for _ in ti.static(range(4)):
            y = y * (1.5 - 0.5 * r2 * y * y)
        res = y
    else:
        i = 0x5F3759DF - (ti.bit_cast(ti.cast(r2, ti.f32), ti.i32) >> 1)
        y = ti.cast(ti.bit_cast(i, ti.f32), ti.f64)
        for _ in ti.static(range(4)):
            y = y * (1.5 - 0.5 * r2 * y * y)
        res = y
    return res


def make(v: int):
    @ti.kernel
    def k(src: ti.types.ndarray(), tgt: ti.types.ndarray(), out: ti.types.ndarray(), rep: ti.i32):
        for _ in range(1):
            for _r in range(rep):
                for i in range(NT):
                    px, py, pz = tgt[i, 0], tgt[i, 1], tgt[i, 2]
                    ax, ay, az = 0.0, 0.0, 0.0
                    for e in range(NS):
                        rx, ry, rz = px - src[0, e], py - src[1, e], pz - src[2, e]
                        inv = inv_sqrt(rx * rx + ry * ry + rz * rz, v)
                        f = src[3, e] * inv * inv * inv
                        ax -= f * rx
                        ay -= f * ry
                        az -= f * rz
                    out[i, 0] += ax
                    out[i, 1] += ay
                    out[i, 2] += az
    return k


def main() -> None:
    rng = np.random.default_rng(1)
    src = ti.ndarray(ti.f64, shape=(4, NS))
    src.from_numpy(np.vstack([rng.uniform(-3, 3, (3, NS)), rng.uniform(0.5, 1, (1, NS))]))
    tgt = ti.ndarray(ti.f64, shape=(NT, 3))
    tgt.from_numpy(rng.uniform(-0.5, 0.5, (NT, 3)))
    out = ti.ndarray(ti.f64, shape=(NT, 3))
    ref = None
    for v in range(5):
        k = make(v)
        out.from_numpy(np.zeros((NT, 3)))
        k(src, tgt, out, 1)
        a = out.to_numpy()
        ref = a if ref is None else ref
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            k(src, tgt, out, REP)
            ts.append(time.perf_counter() - t0)
        print(f"variant {v}: {min(ts) / (REP * NS * NT) * 1e9:.3f} ns/pair, "
              f"max |da| / max |a| = {np.abs(a - ref).max() / np.abs(ref).max():.2e}", flush=True)


if __name__ == "__main__":
    main()

"""Probe (issue 24, item 5): how fast can numba run W1 (one trajectory, 80,000 RK4 steps of the half car on the
sine road) when written flat, against the optimised scalar C loop (halfcar_rk4_opt.c) in the same process?

Three numba versions of the same loop as the C peer (FMA contraction allowed, the road's sincos once per
distinct time and the rear by angle addition, reciprocal masses, the inline sincos of
ridechaos.integrate.vecmath), differing only in where the state lives:

* ``arrays``: parameters in an array, state and stages in arrays (what a generic kernel passes around);
* ``param tuple``: the parameters copied into a tuple at entry (values LLVM can keep in registers: a store to
  an array may alias a parameter array, a tuple never), state and stages in arrays;
* ``state tuples``: parameters and state as tuples, the stages returned as tuples (everything in registers).

The finding (docs/performance.md): the gap between a generic kernel and the C loop is where the state lives,
not the arithmetic.  Correctness: every version's final state equals the C loop's to 1e-9 (exit 1 otherwise).

Run: python benchmarks/probe_single_trajectory.py [--repeats 9]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def build():
    from numba import njit

    from ridechaos.integrate.vecmath import sincos_reduced as trig

    fm = {"contract"}

    @njit(fastmath=fm, inline="always")
    def road(q, t):
        s, c = trig(q[27] * t)
        a = q[26]
        aw = a * q[27]
        return a * s, a * (s * q[28] + c * q[29]), aw * c, aw * (c * q[28] - s * q[29])

    @njit(fastmath=fm, inline="always")
    def rhs_arr(q, r, y, out):
        sth, cth = trig(y[1])
        xf = q[22] + y[0] - y[2] - q[12] * sth
        xr = q[23] + y[0] - y[3] + q[13] * sth
        vf = y[4] - y[6] - q[12] * cth * y[5]
        vr = y[4] - y[7] + q[13] * cth * y[5]
        ff = (q[4] + q[15] * xf * xf) * xf + (q[8] + q[17] * vf * vf) * vf
        fr = (q[5] + q[16] * xr * xr) * xr + (q[9] + q[18] * vr * vr) * vr
        zf = q[24] + y[2] - r[0]
        zr = q[25] + y[3] - r[1]
        nf = max(-((q[6] + q[19] * zf * zf) * zf + q[10] * (y[6] - r[2])), q[21])
        nr = max(-((q[7] + q[20] * zr * zr) * zr + q[11] * (y[7] - r[3])), q[21])
        out[0], out[1], out[2], out[3] = y[4], y[5], y[6], y[7]
        out[4] = -(ff + fr) * q[30] - q[14]
        out[5] = (ff * q[12] - fr * q[13]) * cth * q[31]
        out[6] = (ff + nf) * q[32] - q[14]
        out[7] = (fr + nr) * q[33] - q[14]

    @njit(fastmath=fm, inline="always")
    def rhs_tup(q, r, y):
        sth, cth = trig(y[1])
        xf = q[22] + y[0] - y[2] - q[12] * sth
        xr = q[23] + y[0] - y[3] + q[13] * sth
        vf = y[4] - y[6] - q[12] * cth * y[5]
        vr = y[4] - y[7] + q[13] * cth * y[5]
        ff = (q[4] + q[15] * xf * xf) * xf + (q[8] + q[17] * vf * vf) * vf
        fr = (q[5] + q[16] * xr * xr) * xr + (q[9] + q[18] * vr * vr) * vr
        zf = q[24] + y[2] - r[0]
        zr = q[25] + y[3] - r[1]
        nf = max(-((q[6] + q[19] * zf * zf) * zf + q[10] * (y[6] - r[2])), q[21])
        nr = max(-((q[7] + q[20] * zr * zr) * zr + q[11] * (y[7] - r[3])), q[21])
        return (y[4], y[5], y[6], y[7], -(ff + fr) * q[30] - q[14], (ff * q[12] - fr * q[13]) * cth * q[31],
                (ff + nf) * q[32] - q[14], (fr + nr) * q[33] - q[14])

    @njit(fastmath=fm, inline="always")
    def as_tuple(p):
        return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14],
                p[15], p[16], p[17], p[18], p[19], p[20], p[21], p[22], p[23], p[24], p[25], p[26], p[27], p[28],
                p[29], 1 / p[0], 1 / p[1], 1 / p[2], 1 / p[3])

    @njit(fastmath=fm, inline="always")
    def axpy(y, w, k):
        return (y[0] + w * k[0], y[1] + w * k[1], y[2] + w * k[2], y[3] + w * k[3], y[4] + w * k[4],
                y[5] + w * k[5], y[6] + w * k[6], y[7] + w * k[7])

    def make_arrays(param_tuple):
        @njit(fastmath=fm)
        def run(p, y, h, nsteps):
            if param_tuple:
                q = as_tuple(p)
            else:
                q = np.empty(34)
                q[:30] = p[:30]
                for i in range(4):
                    q[30 + i] = 1 / p[i]
            k1, k2, k3, k4, yt = np.empty(8), np.empty(8), np.empty(8), np.empty(8), np.empty(8)
            h2, h6, h3 = 0.5 * h, h / 6, h / 3
            r0 = road(q, 0.0)
            for step in range(nsteps):
                rm = road(q, step * h + h2)
                r1 = road(q, (step + 1) * h)
                rhs_arr(q, r0, y, k1)
                for m in range(8):
                    yt[m] = y[m] + h2 * k1[m]
                rhs_arr(q, rm, yt, k2)
                for m in range(8):
                    yt[m] = y[m] + h2 * k2[m]
                rhs_arr(q, rm, yt, k3)
                for m in range(8):
                    yt[m] = y[m] + h * k3[m]
                rhs_arr(q, r1, yt, k4)
                tot = 0.0
                for m in range(8):
                    y[m] += h6 * (k1[m] + k4[m]) + h3 * (k2[m] + k3[m])
                    tot += y[m]
                if not math.isfinite(tot):
                    return step + 1
                r0 = r1
            return nsteps
        return run

    @njit(fastmath=fm)
    def run_tuples(p, ya, h, nsteps):
        q = as_tuple(p)
        y = (ya[0], ya[1], ya[2], ya[3], ya[4], ya[5], ya[6], ya[7])
        h2, h6, h3 = 0.5 * h, h / 6, h / 3
        r0 = road(q, 0.0)
        done = nsteps
        for step in range(nsteps):
            rm = road(q, step * h + h2)
            r1 = road(q, (step + 1) * h)
            k1 = rhs_tup(q, r0, y)
            k2 = rhs_tup(q, rm, axpy(y, h2, k1))
            k3 = rhs_tup(q, rm, axpy(y, h2, k2))
            k4 = rhs_tup(q, r1, axpy(y, h, k3))
            y = (y[0] + h6 * (k1[0] + k4[0]) + h3 * (k2[0] + k3[0]), y[1] + h6 * (k1[1] + k4[1]) + h3 * (k2[1] + k3[1]),
                 y[2] + h6 * (k1[2] + k4[2]) + h3 * (k2[2] + k3[2]), y[3] + h6 * (k1[3] + k4[3]) + h3 * (k2[3] + k3[3]),
                 y[4] + h6 * (k1[4] + k4[4]) + h3 * (k2[4] + k3[4]), y[5] + h6 * (k1[5] + k4[5]) + h3 * (k2[5] + k3[5]),
                 y[6] + h6 * (k1[6] + k4[6]) + h3 * (k2[6] + k3[6]), y[7] + h6 * (k1[7] + k4[7]) + h3 * (k2[7] + k3[7]))
            if not math.isfinite(y[0] + y[1] + y[2] + y[3] + y[4] + y[5] + y[6] + y[7]):
                done = step + 1
                break
            r0 = r1
        for m in range(8):
            ya[m] = y[m]
        return done

    return {"numba arrays": make_arrays(False), "numba param tuple": make_arrays(True),
            "numba state tuples": run_tuples}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    import bench_rk4 as B

    cfg = B.build_config()
    p = B.pack_c_parameters(cfg)
    h = 1 / cfg.road.frequency / B.STEPS_PER_PERIOD
    cands, _, _ = B.make_candidates(cfg)
    runs = {"optimised C": cands[B.C_OPTIMISED]}
    for name, fn in build().items():
        def timed(fn=fn):
            y = np.zeros(8)
            t = time.perf_counter()
            fn(p, y, h, B.NSTEPS)
            return time.perf_counter() - t, y
        runs[name] = timed
    finals = {k: f()[1] for k, f in runs.items()}  # warm-up (compiles)
    ref = finals["optimised C"]
    best = {k: math.inf for k in runs}
    for _ in range(max(1, args.repeats)):
        for k, f in runs.items():
            best[k] = min(best[k], f()[0])
    bad = False
    for k in runs:
        err = float(np.max(np.abs(finals[k] - ref)))
        ok = err <= 1e-9
        bad |= not ok
        print(f"{k:22s} {1e3 * best[k]:7.2f} ms   {best['optimised C'] / best[k]:5.2f}x the optimised C   "
              f"final state within {err:.1e}{'' if ok else '  MISMATCH'}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())

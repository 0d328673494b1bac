"""W3: an ensemble of 1024 trajectories (32 x 32 grid f in [1, 6] Hz, A in [0.01, 0.1] m, 100 periods x 400 RK4
steps, from rest) on all cores, against its peers in the same run.

Candidates (best of ``--repeats`` after a warm-up, interleaved so that a noisy machine hits all alike):

* ``ridechaos ensemble``: :func:`ridechaos.analysis.ensemble.ensemble` on its default kernel, the members in
  SIMD lanes (:mod:`ridechaos.integrate.lanes`: blocks of 16 members on AVX2 shared among threads, with the
  observers: stroboscopic samples, window statistics, divergence bound), end to end including the packing of
  every member's configuration.
* ``ridechaos exact``: the same with ``solver.ensemble = "exact"``, one numba ``prange`` call over the members
  running the package's generic scalar stepping kernel with its recorder (the reference).
* ``C loop, OpenMP``: ``halfcar_rk4.c``'s ``halfcar_rk4_ensemble`` (the hand-written loop of bench_rk4.py,
  members shared among threads by ``#pragma omp parallel for``), ``gcc -O3 -march=native -ffp-contract=off
  -fopenmp``; ``C loop, 1 thread`` the same without ``-fopenmp``.
* ``optimised C, OpenMP``: ``halfcar_rk4_opt.c`` (bench_rk4.py's optimised scalar peer: FMA, 6 sincos per
  step) with OpenMP, the bar of a lane kernel.
* ``SIMD C lanes, OpenMP``: ``halfcar_rk4_simd.c``, 8 members per block in SIMD lanes (structure of arrays,
  ``#pragma omp simd``, the inline sincos of ridechaos.integrate.vecmath in C), blocks shared among threads:
  the limit a lane kernel aims at.  ``SIMD C + near sincos``: the same built with ``-DNEAR_SINCOS``, the
  lanes' block-wise near-zero pitch sincos (vecmath.sincos_rows) ported back: the limit beyond it.
* ``plain numba prange``: the same equations written as one flat ``@njit(parallel=True)`` function (no plug-in
  dispatch, no observer), the way a numba user would write it.

Correctness: every candidate's final states must equal ``ridechaos exact``'s to 1e-9 relative to each state's
max |.| (exit 1 otherwise), except the lanes' and the optimised peers', which round otherwise (FMA, the inline
sincos: their chaotic members part; the fraction within 1e-7 is printed).  Target on 2 cores: ridechaos >= 16 M RK4 steps/s total.

Run: python benchmarks/bench_ensemble.py [--json FILE] [--side 32] [--repeats 3]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
TOLERANCE = 1e-9  # final states, relative to each state's max |.| over the members
#: The optimised scalar C peer with OpenMP (FMA and shared sincos round differently, so its chaotic members
#: part from the others': its agreement is reported as the fraction of members within OPT_TOLERANCE).
OPTIMISED = "optimised C, OpenMP"
#: The SIMD C loop (members in lanes, inline sincos), the limit a lane kernel aims at; agreement as OPTIMISED.
SIMD = "SIMD C lanes, OpenMP"
#: The same with the lanes' block-wise near-zero pitch sincos ported back (-DNEAR_SINCOS): the limit beyond it.
SIMD_NEAR = "SIMD C + near sincos"
#: The package's default ensemble (SIMD lanes) and its scalar reference kernel.
LANES = "ridechaos ensemble"
EXACT = "ridechaos exact"
OPT_TOLERANCE = 1e-7
PERIODS = 100


def compile_c_simd(near: bool = False) -> ctypes.CDLL:
    """halfcar_rk4_simd.c (members in SIMD lanes, inline sincos) with OpenMP, called as ``halfcar_rk4_ensemble``;
    ``near``: built with -DNEAR_SINCOS (the lanes' block-wise near-zero pitch sincos ported back)."""
    import bench_rk4

    dll = bench_rk4.compile_c("_omp_near" if near else "_omp", ("-fopenmp",) + (("-DNEAR_SINCOS",) if near else ()),
                              source=bench_rk4.SIMD_SOURCE, flags=bench_rk4.SIMD_CFLAGS)
    fn = dll.halfcar_rk4_simd_ensemble
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_long, ctypes.c_long] + [ctypes.c_void_p] * 2
    dll.halfcar_rk4_ensemble = fn
    return dll


def compile_c_ensemble(openmp: bool, optimised: bool = False) -> ctypes.CDLL:
    """The reference C ensemble (halfcar_rk4.c) or, with ``optimised``, the optimised scalar peer's
    (halfcar_rk4_opt.c: FMA, 6 sincos per step), with or without OpenMP; called as ``halfcar_rk4_ensemble``."""
    import bench_rk4

    extra = {"source": bench_rk4.OPT_SOURCE, "flags": bench_rk4.OPT_CFLAGS} if optimised else {}
    dll = bench_rk4.compile_c("_omp" if openmp else "", ("-fopenmp",) if openmp else (), **extra)
    fn = dll.halfcar_rk4_opt_ensemble if optimised else dll.halfcar_rk4_ensemble
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_long, ctypes.c_long] + [ctypes.c_void_p] * 2
    dll.halfcar_rk4_ensemble = fn
    return dll


def plain_numba():
    """The half car's RK4 written flat in one parallel numba function (a numba user's own loop)."""
    from numba import njit, prange

    @njit(inline="always")
    def rhs(t, y, p, out):
        wt = p[27] * t
        s, c = math.sin(wt), math.cos(wt)
        amp = p[26]
        zf = amp * s
        zr = amp * (s * p[28] + c * p[29])
        dzf = amp * p[27] * c
        dzr = amp * p[27] * (c * p[28] - s * p[29])
        sth, cth = math.sin(y[1]), math.cos(y[1])
        lf, lr = p[12], p[13]
        xf = p[22] + y[0] - y[2] - lf * sth
        xr = p[23] + y[0] - y[3] + lr * sth
        vf = y[4] - y[6] - lf * cth * y[5]
        vr = y[4] - y[7] + lr * cth * y[5]
        ff = (p[4] + p[15] * xf * xf) * xf + (p[8] + p[17] * vf * vf) * vf
        fr = (p[5] + p[16] * xr * xr) * xr + (p[9] + p[18] * vr * vr) * vr
        zetf = p[24] + y[2] - zf
        zetr = p[25] + y[3] - zr
        nf = -((p[6] + p[19] * zetf * zetf) * zetf + p[10] * (y[6] - dzf))
        nr = -((p[7] + p[20] * zetr * zetr) * zetr + p[11] * (y[7] - dzr))
        nf = nf if nf >= p[21] else p[21]
        nr = nr if nr >= p[21] else p[21]
        g = p[14]
        out[0], out[1], out[2], out[3] = y[4], y[5], y[6], y[7]
        out[4] = -(ff + fr) / p[0] - g
        out[5] = (ff * lf - fr * lr) * cth / p[1]
        out[6] = (ff + nf) / p[2] - g
        out[7] = (fr + nr) / p[3] - g

    @njit(parallel=True)
    def run(P, Y, H, nsteps):
        for i in prange(P.shape[0]):
            y, p, h = Y[i], P[i], H[i]
            k1, k2, k3, k4, yt = np.empty(8), np.empty(8), np.empty(8), np.empty(8), np.empty(8)
            h2, w1, w2 = h * 0.5, h * (1.0 / 6.0), h * (1.0 / 3.0)  # as the C loop: bit-identical results
            for step in range(nsteps):
                t = 0.0 + step * h
                rhs(t, y, p, k1)
                for m in range(8):
                    yt[m] = y[m] + h2 * k1[m]
                rhs(t + 0.5 * h, yt, p, k2)
                for m in range(8):
                    yt[m] = y[m] + h2 * k2[m]
                rhs(t + 0.5 * h, yt, p, k3)
                for m in range(8):
                    yt[m] = y[m] + h * k3[m]
                rhs(0.0 + (step + 1) * h, yt, p, k4)  # the step end, as the kernel
                for m in range(8):
                    y[m] = y[m] + w1 * k1[m] + w2 * k2[m] + w2 * k3[m] + w1 * k4[m]

    return run


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--side", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    import numba

    import bench_rk4
    import ridechaos as rc
    from ridechaos.analysis.ensemble import ensemble, grid_updates

    cfg = rc.default_config()
    spp = cfg.solver.steps_per_period
    ups = grid_updates({"road.frequency": np.linspace(1, 6, args.side),
                        "road.amplitude": np.linspace(0.01, 0.1, args.side)})
    N, nsteps = len(ups), PERIODS * spp
    steps = N * nsteps
    P = np.ascontiguousarray(np.stack([bench_rk4.pack_c_parameters(cfg.replace(u)) for u in ups]))
    H = np.array([1.0 / u["road.frequency"] / spp for u in ups])

    def ridechaos_run(c):
        def f():
            t0 = time.perf_counter()
            r = ensemble(c, ups, periods=PERIODS)
            return time.perf_counter() - t0, r.strobe[:, -1, :]
        return f

    def c_run(dll):
        def f():
            Y, YM, st = np.zeros((N, 8)), np.zeros((N, 8)), np.zeros(N, dtype=np.int64)
            t0 = time.perf_counter()
            dll.halfcar_rk4_ensemble(P.ctypes.data, Y.ctypes.data, H.ctypes.data, nsteps, N, YM.ctypes.data,
                                     st.ctypes.data)
            return time.perf_counter() - t0, Y
        return f

    numba_run = plain_numba()

    def nb_run():
        Y = np.zeros((N, 8))
        t0 = time.perf_counter()
        numba_run(P, Y, H, nsteps)
        return time.perf_counter() - t0, Y

    lanes_cfg = cfg.replace({"solver.ensemble": "lanes"})
    exact_cfg = cfg.replace({"solver.ensemble": "exact"})
    kernel = ensemble(lanes_cfg, ups[:4], periods=2).kernel
    cands = {LANES: ridechaos_run(lanes_cfg), EXACT: ridechaos_run(exact_cfg)}
    try:
        cands["C loop, OpenMP"] = c_run(compile_c_ensemble(True))
        cands["C loop, 1 thread"] = c_run(compile_c_ensemble(False))
        cands[OPTIMISED] = c_run(compile_c_ensemble(True, optimised=True))
        cands[SIMD] = c_run(compile_c_simd())
        cands[SIMD_NEAR] = c_run(compile_c_simd(near=True))
    except (subprocess.CalledProcessError, SystemExit, OSError) as exc:
        print(f"  C peers unavailable: {exc}")
    cands["plain numba prange"] = nb_run
    ensemble(exact_cfg, ups[:4], periods=2)  # compile / load
    numba_run(P[:2], np.zeros((2, 8)), H[:2], 10)
    times = {k: [] for k in cands}
    finals = {}
    names = list(cands)
    for rep in range(args.repeats):
        for k in names[rep % len(names):] + names[:rep % len(names)]:
            dt, y = cands[k]()
            times[k].append(dt)
            finals[k] = y
    ref = finals[EXACT]
    scale = np.maximum(np.nanmax(np.abs(ref), axis=0), 1e-300)
    bad = []
    print(f"ridechaos ensemble benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  ({numba.get_num_threads()} "
          f"threads, {os.cpu_count()} CPUs, {N} members x {PERIODS} periods x {spp} RK4 steps; lanes: {kernel})")
    print(f"  {'candidate':<22} {'best s':>8} {'M steps/s':>10} {'vs ridechaos':>13} {'max rel. diff':>14}")
    rows = []
    best_rc = min(times[LANES])
    for k in names:
        b = min(times[k])
        ok = np.isfinite(ref).all(axis=1)
        per = np.max(np.abs(finals[k][ok] - ref[ok]) / scale, axis=1)
        diff = float(per.max())
        within = float(np.mean(per <= OPT_TOLERANCE))
        if diff > TOLERANCE and k not in (OPTIMISED, SIMD, SIMD_NEAR, LANES):
            bad.append(k)
        rows.append({"name": k, "best_s": b, "steps_per_s": steps / b, "ridechaos_speed_ratio": b / best_rc,
                     "max_rel_diff": diff, "fraction_within_1e-7": within})
        print(f"  {k:<22} {b:8.3f} {steps / b / 1e6:10.2f} {best_rc / b:12.2f}x {diff:14.1e}"
              + (f"  ({within:.0%} of the members within {OPT_TOLERANCE:g}: FMA rounds otherwise, chaotic "
                 "members part)" if k in (OPTIMISED, SIMD, SIMD_NEAR, LANES) else ""))
    print("  target: ridechaos >= 16 M steps/s on 2 cores")
    if args.json:
        args.json.write_text(json.dumps({"seconds": best_rc, "steps": steps, "threads": numba.get_num_threads(),
                                         "kernel": kernel, "results": rows}, indent=2))
    if bad:
        print(f"bench_ensemble: final states differ beyond {TOLERANCE:g}: {', '.join(bad)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""W3c: the controlled ensemble, W3's 1024 members (32 x 32 grid f in [1, 6] Hz, A in [0.01, 0.1] m, from rest)
under Pyragas delayed feedback (body signals, the default gains, tau = T): 1 forcing period uncontrolled, the
switch-on, 99 periods controlled, 400 RK4 steps a period (40,000 steps a member), on all cores.

Candidates (best of ``--repeats`` after a warm-up, interleaved):

* ``ridechaos lanes``: :func:`ridechaos.control.ensemble.controlled_ensemble` on its default kernel, the
  closed loops in SIMD lanes with one delay history per lane (:mod:`ridechaos.control.lane_loop`), end to end:
  each member's loop assembled and its controller designed, both stretches, the stroboscopic samples, window
  statistics and convergence verdicts.
* ``ridechaos exact``: the same with ``solver.ensemble = "exact"`` (the scalar loop kernel, bit for bit
  ``simulate_controlled``).
* ``optimised C, OpenMP``: ``halfcar_rk4_opt.c``'s ``halfcar_rk4_opt_pyragas_ensemble``, the hand-written
  loop for tau = L h (direct reads of the history at the grid stages, the Hermite midpoint at the mid stages)
  with FMA, 6 sincos a step and reciprocal masses, ``gcc -O3 -march=native -ffp-contract=fast -fopenmp``:
  the bar (issue 24: the lanes >= 4x).  It has no observers.
* ``SIMD C lanes, OpenMP`` and ``SIMD C + near sincos``: ``halfcar_rk4_simd_pyragas.c``'s
  ``halfcar_rk4_simd_pyragas_ensemble``, the same loop with 8 members per block in SIMD lanes (structure of
  arrays, ``#pragma omp simd``, the inline sincos; each block keeps its lanes' ring, read with vector loads when
  the block's members share their delay in steps, as here), built as bench_ensemble.py builds the passive
  ``halfcar_rk4_simd.c`` (the second with ``-DNEAR_SINCOS``): the limit a controlled lane kernel aims at.  No
  observers either.

Correctness: the lanes' final states against the exact kernel's, and the C peer's, as the fraction of members
within 1e-7 relative to each state's max |.| (the chaotic members the control does not catch part by
rounding); the lanes must equal the exact kernel's convergence verdicts and status codes (exit 1 otherwise).

``--controller skyhook``, ``groundhook`` or ``lqr`` (lane laws without a delay read) runs the same members under that law,
the lanes against the exact kernel (the C peer is Pyragas's only).

``--on-periods 100 --periods 100`` runs a controlled map's stretches (its default transient): before the
switch-on the lane forms skip the law's terms (the delayed read, the sliding laws' model terms and fuzzy gain).

Run: python benchmarks/bench_controlled_ensemble.py [--json FILE] [--side 32] [--repeats 3] [--controller pyragas]
[--on-periods 1] [--periods 99]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
LANES = "ridechaos lanes"
EXACT = "ridechaos exact"
OPTIMISED = "optimised C, OpenMP"
SIMD = "SIMD C lanes, OpenMP"
SIMD_NEAR = "SIMD C + near sincos"
WITHIN = 1e-7
ON, PERIODS = 1, 99


def compile_peer() -> ctypes.CDLL:
    import bench_rk4

    dll = bench_rk4.compile_c("_omp", ("-fopenmp",), source=bench_rk4.OPT_SOURCE, flags=bench_rk4.OPT_CFLAGS)
    fn = dll.halfcar_rk4_opt_pyragas_ensemble
    fn.restype = None
    fn.argtypes = ([ctypes.c_void_p] * 4 + [ctypes.c_long, ctypes.c_long, ctypes.c_void_p]
                   + [ctypes.c_long, ctypes.c_long] + [ctypes.c_void_p] * 2)
    return dll


def compile_simd(near: bool = False) -> ctypes.CDLL:
    """halfcar_rk4_simd_pyragas.c with OpenMP, built as bench_ensemble.py builds halfcar_rk4_simd.c; ``near``:
    -DNEAR_SINCOS."""
    import bench_rk4

    dll = bench_rk4.compile_c("_omp_near" if near else "_omp", ("-fopenmp",) + (("-DNEAR_SINCOS",) if near else ()),
                              source=bench_rk4.SIMD_PYRAGAS_SOURCE, flags=bench_rk4.SIMD_CFLAGS)
    fn = dll.halfcar_rk4_simd_pyragas_ensemble
    fn.restype = None
    fn.argtypes = ([ctypes.c_void_p] * 4 + [ctypes.c_long, ctypes.c_long, ctypes.c_void_p]
                   + [ctypes.c_long, ctypes.c_long] + [ctypes.c_void_p] * 2)
    dll.halfcar_rk4_opt_pyragas_ensemble = fn  # c_run calls every build by this name
    return dll


def main() -> int:
    global ON, PERIODS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--side", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--controller", default="pyragas", choices=("pyragas", "skyhook", "groundhook", "lqr",
                                                                    "sliding-delayed", "fuzzy-sliding-delayed",
                                                                    "fuzzy-sliding-ni"))
    parser.add_argument("--on-periods", type=int, default=1,
                        help="uncontrolled periods before the switch-on (a controlled map's transient: 100)")
    parser.add_argument("--periods", type=int, default=99, help="controlled periods")
    args = parser.parse_args()
    ON, PERIODS = args.on_periods, args.periods
    ctl = args.controller
    import numba

    import bench_rk4
    import ridechaos as rc
    from ridechaos.analysis.ensemble import grid_updates
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.control.pyragas import gain_matrix

    cfg = rc.default_config()
    spp = cfg.solver.steps_per_period
    ups = grid_updates({"road.frequency": np.linspace(1, 6, args.side),
                        "road.amplitude": np.linspace(0.01, 0.1, args.side)})
    N, nsteps = len(ups), (ON + PERIODS) * spp
    steps = N * nsteps
    P = np.ascontiguousarray(np.stack([bench_rk4.pack_c_parameters(cfg.replace(u)) for u in ups]))
    H = np.array([1.0 / u["road.frequency"] / spp for u in ups])
    K = np.ascontiguousarray(gain_matrix(cfg).ravel())
    Ls = np.full(N, spp, dtype=np.int64)  # tau = T = spp h
    nbuf = 1 << (spp + 4).bit_length()

    def rc_run(c):
        def f():
            t0 = time.perf_counter()
            r = controlled_ensemble(c, ctl, ups, on_periods=ON, periods=PERIODS)
            return time.perf_counter() - t0, r
        return f

    def c_run(dll):
        def f():
            Y, YM, st = np.zeros((N, 8)), np.zeros((N, 8)), np.zeros(N, dtype=np.int64)
            t0 = time.perf_counter()
            dll.halfcar_rk4_opt_pyragas_ensemble(P.ctypes.data, K.ctypes.data, Y.ctypes.data, H.ctypes.data, nsteps,
                                                 ON * spp, Ls.ctypes.data, nbuf, N, YM.ctypes.data, st.ctypes.data)
            return time.perf_counter() - t0, Y
        return f

    lanes_cfg = cfg.replace({"solver.ensemble": "lanes"})
    exact_cfg = cfg.replace({"solver.ensemble": "exact"})
    cands = {LANES: rc_run(lanes_cfg), EXACT: rc_run(exact_cfg)}
    try:
        if ctl == "pyragas":
            cands[OPTIMISED] = c_run(compile_peer())
            cands[SIMD] = c_run(compile_simd())
            cands[SIMD_NEAR] = c_run(compile_simd(near=True))
    except (subprocess.CalledProcessError, SystemExit, OSError) as exc:
        print(f"  C peer unavailable: {exc}")
    kernel = controlled_ensemble(lanes_cfg, ctl, ups[:2], on_periods=1, periods=4).kernel  # compile / load
    controlled_ensemble(exact_cfg, ctl, ups[:2], on_periods=1, periods=4)
    times = {k: [] for k in cands}
    out = {}
    names = list(cands)
    for rep in range(args.repeats):
        for k in names[rep % len(names):] + names[:rep % len(names)]:
            dt, r = cands[k]()
            times[k].append(dt)
            out[k] = r
    ref = out[EXACT]
    ref_y = ref.strobe[:, -1, :]
    scale = np.maximum(np.nanmax(np.abs(ref_y), axis=0), 1e-300)
    bad = []
    if not (np.array_equal(out[LANES].codes, ref.codes) and np.array_equal(out[LANES].converged, ref.converged)):
        bad.append(LANES)
    print(f"ridechaos controlled ensemble benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  "
          f"({numba.get_num_threads()} threads, {os.cpu_count()} CPUs, {N} members x {ON} + {PERIODS} periods x "
          f"{spp} RK4 steps, {ctl}; lanes: {kernel}; {int(ref.converged.sum())} members converged)")
    print(f"  {'candidate':<22} {'best s':>8} {'M steps/s':>10} {'vs optimised C':>15} {'within 1e-7':>12} "
          f"{'vs exact':>9}")
    rows = []
    bar = min(times[OPTIMISED]) if OPTIMISED in times else None
    for k in names:
        b = min(times[k])
        y = out[k] if k in (OPTIMISED, SIMD, SIMD_NEAR) else out[k].strobe[:, -1, :]
        ok = np.isfinite(ref_y).all(axis=1)
        within = float(np.mean(np.max(np.abs(y[ok] - ref_y[ok]) / scale, axis=1) <= WITHIN))
        rows.append({"name": k, "best_s": b, "steps_per_s": steps / b,
                     "ratio_to_optimised_c": (bar / b) if bar else None, "fraction_within_1e-7": within})
        rows[-1]["ratio_to_exact"] = min(times[EXACT]) / b
        ratio = f"{bar / b:14.2f}x" if bar else f"{'-':>15}"
        print(f"  {k:<22} {b:8.3f} {steps / b / 1e6:10.2f} {ratio} {within:12.1%} {min(times[EXACT]) / b:8.2f}x")
    if ctl == "pyragas":
        print("  target (issue 24): ridechaos lanes >= 4x the optimised scalar C")
    if args.json:
        args.json.write_text(json.dumps({"controller": ctl, "on_periods": ON, "periods": PERIODS, "steps": steps,
                                         "threads": numba.get_num_threads(),
                                         "kernel": kernel, "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                         "controlled": int(ref.converged.sum()), "results": rows}, indent=2))
    if bad:
        print("bench_controlled_ensemble: the lanes' codes or verdicts differ from the exact kernel's")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

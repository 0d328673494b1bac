"""W3f: the full car's ensemble, 512 rolling trajectories (16 x 32 grid f in [1, 6] Hz, A in [0.01, 0.1] m,
``fullcar.track_phase`` 0.7 rad so that the car rolls and its four corners differ; 100 periods x 400 RK4 steps,
from rest) on all cores, against its peers in the same run.

Candidates (best of ``--repeats`` after a warm-up, interleaved so that a noisy machine hits all alike):

* ``ridechaos full car``: :func:`ridechaos.analysis.ensemble.ensemble` with ``model="fullcar"`` on its default
  kernel, the members in SIMD lanes (:mod:`ridechaos.models.fullcar`'s lane form: 14 states, both tracks'
  roads and the pitch and roll sincos in lanes), end to end with the packing and the observers (stroboscopic
  samples, window statistics of the 14 states and 24 corner outputs, divergence bound);
* ``ridechaos full car exact``: the same with ``solver.ensemble = "exact"``, the scalar reference kernel;
* ``optimised C, OpenMP``: ``fullcar_rk4_opt.c``, the same car written as a fast scalar loop by hand (FMA,
  the road's sincos once per distinct time with the rear and the right track by angle addition, sincos of
  pitch and roll once per stage, reciprocals; members shared among threads), ``gcc -O3 -march=native
  -ffp-contract=fast -fopenmp``: the bar.

Correctness: the final states of every candidate against the exact kernel's, as the fraction of members within
1e-7 relative to each state's max |.| (FMA, angle addition and the inline sincos round otherwise, so chaotic
members part); fewer than half of the members within it is a failure (exit 1).

Run: python benchmarks/bench_fullcar_ensemble.py [--json FILE] [--repeats 3]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
SOURCE = HERE / "fullcar_rk4_opt.c"
PERIODS = 100
TOLERANCE = 1e-7
LANES, EXACT, OPTIMISED = "ridechaos full car", "ridechaos full car exact", "optimised C, OpenMP"
CONFIG = {"fullcar.track_phase": 0.7}


def pack_c_parameters(cfg) -> np.ndarray:
    """The C loop's parameter vector, from the configuration: bench_rk4's half-car layout, then the half
    tracks, the roll inertia and the right track's shift [s]."""
    import bench_rk4

    f = cfg.fullcar
    extra = [0.5 * f.track_front, 0.5 * f.track_rear, f.roll_inertia,
             f.track_phase / (2 * math.pi) / cfg.road.frequency]
    return np.concatenate([bench_rk4.pack_c_parameters(cfg), extra])


def compile_c() -> ctypes.CDLL:
    import bench_rk4

    dll = bench_rk4.compile_c("_omp", ("-fopenmp",), source=SOURCE, flags=bench_rk4.OPT_CFLAGS)
    fn = dll.fullcar_rk4_opt_ensemble
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_long, ctypes.c_long] + [ctypes.c_void_p] * 2
    return dll


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    import numba

    import ridechaos as rc
    from ridechaos.analysis.ensemble import ensemble, grid_updates

    cfg = rc.default_config().replace(CONFIG)
    if cfg.stops.enabled or cfg.road.kind != "sine":
        sys.exit("bench_fullcar_ensemble: the C peer has no stops and a sine road")
    spp = cfg.solver.steps_per_period
    ups = grid_updates({"road.amplitude": np.linspace(0.01, 0.1, 16), "road.frequency": np.linspace(1, 6, 32)})
    N, nsteps = len(ups), PERIODS * spp
    steps = N * nsteps
    P = np.ascontiguousarray(np.stack([pack_c_parameters(cfg.replace(u)) for u in ups]))
    H = np.array([1.0 / u["road.frequency"] / spp for u in ups])

    def ridechaos_run(c):
        def f():
            t0 = time.perf_counter()
            r = ensemble(c, ups, periods=PERIODS, model="fullcar")
            return time.perf_counter() - t0, r.strobe[:, -1, :]
        return f

    def c_run(dll):
        def f():
            Y, YM, st = np.zeros((N, 14)), np.zeros((N, 14)), np.zeros(N, dtype=np.int64)
            t0 = time.perf_counter()
            dll.fullcar_rk4_opt_ensemble(P.ctypes.data, Y.ctypes.data, H.ctypes.data, nsteps, N, YM.ctypes.data,
                                         st.ctypes.data)
            return time.perf_counter() - t0, Y
        return f

    lanes_cfg = cfg.replace({"solver.ensemble": "lanes"})
    exact_cfg = cfg.replace({"solver.ensemble": "exact"})
    kernel = ensemble(lanes_cfg, ups[:4], periods=2, model="fullcar").kernel  # compile / load
    ensemble(exact_cfg, ups[:4], periods=2, model="fullcar")
    cands = {LANES: ridechaos_run(lanes_cfg), EXACT: ridechaos_run(exact_cfg), OPTIMISED: c_run(compile_c())}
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
    ok = np.isfinite(ref).all(axis=1)
    print(f"ridechaos full-car ensemble benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  "
          f"({numba.get_num_threads()} threads, {os.cpu_count()} CPUs, {N} members x {PERIODS} periods x {spp} RK4 "
          f"steps; lanes: {kernel})")
    print(f"  {'candidate':<26} {'best s':>8} {'M steps/s':>10} {'vs opt. C':>10} {'within 1e-7':>12}")
    rows, bad = [], []
    c_best = min(times[OPTIMISED])
    for k in names:
        b = min(times[k])
        per = np.max(np.abs(finals[k][ok] - ref[ok]) / scale, axis=1)
        within = float(np.mean(per <= TOLERANCE))
        if within < 0.5:
            bad.append(k)
        rows.append({"name": k, "best_s": b, "all_s": times[k], "steps_per_s": steps / b,
                     "ratio_to_optimised_c": c_best / b, "fraction_within_1e-7": within})
        print(f"  {k:<26} {b:8.3f} {steps / b / 1e6:10.2f} {c_best / b:9.2f}x {within:11.0%}")
    if args.json:
        args.json.write_text(json.dumps({"steps": steps, "threads": numba.get_num_threads(), "kernel": kernel,
                                         "members": N, "periods": PERIODS, "config": CONFIG, "results": rows},
                                        indent=2))
    if bad:
        print(f"  FAILED: {', '.join(bad)} agree with the exact kernel on fewer than half of the members")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

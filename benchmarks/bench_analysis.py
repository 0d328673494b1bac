"""Speed of the analyses: the paper-resolution up/down sweep, and Lyapunov exponents against a plain run.

Run from the repository root: ``python benchmarks/bench_analysis.py [--json out.json]``.

W2 (issue 3): the up/down sweep of the paper's Figure 2 at paper resolution, 201 frequencies x 100
forcing periods x 400 steps per period, both directions (16.08 M RK4 steps), on the default
configuration; beside it, in the same run, the hand-written C loop of bench_rk4.py integrating the
same number of steps (one 80 s trajectory repeated), so that the ratio is machine independent.
Target: < 2.5 s (the C loop ~1.8 s on the machines the target was set on).

Lyapunov (issue 3): the largest exponent through the variational equations (8 + 8 states) and the
full spectrum (8 + 64 states) over 200 forcing periods, against a plain run of the same periods
(ridechaos.simulate, keep_trajectory=False).  Targets: at most 3x and 12x.  Both on the default kernel
(``solver.trajectory = "fast"``: the plain run and the one-vector exponent in registers, the spectrum on the
reference) and, for the exponent's gain, the plain run and the exponent on the reference kernel.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

REPEATS = 3


def best(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def interleaved(fns, repeats=REPEATS):
    """(best, median) of each function over ``repeats`` rounds running each once in turn, so that a slow spell
    of a shared machine hits all alike and their ratios hold."""
    times = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            start = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - start)
    return [(min(t), statistics.median(t)) for t in times]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args()

    import ridechaos as rc
    from ridechaos.analysis.lyapunov import lyapunov
    from ridechaos.analysis.sweep import sweep

    import bench_rk4

    cfg = rc.default_config()
    sweep_cfg = cfg.replace({"sweep.num": 201, "sweep.transient_periods": 60, "sweep.record_periods": 40})
    steps = 2 * 201 * 100 * 400
    # warm-up (compilation or cache load)
    sweep(sweep_cfg.replace({"sweep.num": 3, "sweep.transient_periods": 1, "sweep.record_periods": 1}))
    lyapunov(cfg, transient_periods=0, periods=10)
    lyapunov(cfg, spectrum=True, transient_periods=0, periods=10)
    rc.simulate(cfg, periods=10, keep_trajectory=False)

    results = {}
    results["sweep_s"] = best(lambda: sweep(sweep_cfg), repeats=2)

    c_cfg = bench_rk4.build_config()
    dll = bench_rk4.compile_c()
    if dll is not None:
        p_c = bench_rk4.pack_c_parameters(c_cfg)
        h = 1 / 2.5 / 400
        ymax = np.zeros(8)

        def c_run():
            for _ in range(steps // 80_000):
                y = np.zeros(8)
                dll.halfcar_rk4(p_c.ctypes.data, y.ctypes.data, 0.0, h, 80_000, ymax.ctypes.data)

        results["c_loop_same_steps_s"] = best(c_run)
    periods = 200
    exact = cfg.replace({"solver.trajectory": "exact"})  # the reference kernel, for the register kernel's gain
    lyapunov(exact, transient_periods=0, periods=10)
    rc.simulate(exact, periods=10, keep_trajectory=False)
    plain, lle, spec, plain_x, lle_x = interleaved(
        [lambda: rc.simulate(cfg, periods=periods, keep_trajectory=False),
         lambda: lyapunov(cfg, transient_periods=0, periods=periods),
         lambda: lyapunov(cfg, spectrum=True, transient_periods=0, periods=periods),
         lambda: rc.simulate(exact, periods=periods, keep_trajectory=False),
         lambda: lyapunov(exact, transient_periods=0, periods=periods)], repeats=9)
    results.update(plain_run_s=plain, lle_s=lle, spectrum_s=spec, plain_run_exact_s=plain_x, lle_exact_s=lle_x)

    # continuation: one Newton (corrector) iteration = the variational period map plus two plain ones for G_p
    from ridechaos.analysis.continuation import FlowMap, car_builder, continue_orbits, _Problem

    pmap = FlowMap(car_builder(cfg, "road.frequency"), cfg.solver.steps_per_period)
    x1 = pmap.iterate(np.zeros(8), 2.5, 200)[0]
    one_period = best(lambda: pmap.iterate(x1, 2.5, 1, True), repeats=20)
    newton = best(lambda: _Problem(pmap, 1, 2.5).evaluate(x1, 2.5), repeats=20)
    branch_down = best(lambda: continue_orbits(cfg, start=6.0, stop=1.0, ds=0.02, ds_max=0.05), repeats=2)
    branch_up = best(lambda: continue_orbits(cfg, start=1.0, stop=6.0, ds=0.02, ds_max=0.05), repeats=2)
    br = continue_orbits(cfg, start=6.0, stop=1.0, ds=0.02, ds_max=0.05)
    results.update(variational_period_s=one_period, newton_iteration_s=newton, branch_6_to_1_s=branch_down,
                   branch_1_to_6_s=branch_up)

    print(f"ridechaos analysis benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}")
    sw, _ = results["sweep_s"]
    print(f"  W2 up/down sweep, 201 x 100 periods x 400 steps ({steps / 1e6:.2f} M steps): best {sw:.2f} s, "
          f"{steps / sw / 1e6:.2f} M steps/s   target < 2.5 s: {'met' if sw < 2.5 else 'NOT met'}")
    if "c_loop_same_steps_s" in results:
        c, _ = results["c_loop_same_steps_s"]
        print(f"     C loop, the same number of steps:            best {c:.2f} s   ratio sweep / C = {sw / c:.2f}")
    p, _ = plain
    print(f"  plain run, {periods} periods:          {p * 1e3:8.1f} ms")
    print(f"  largest exponent (8 + 8 states):   {lle[0] * 1e3:8.1f} ms  = {lle[0] / p:5.2f}x plain   target <= 3x: "
          f"{'met' if lle[0] / p <= 3 else 'NOT met'}")
    print(f"  on solver.trajectory = exact: plain {plain_x[0] * 1e3:.1f} ms, largest exponent {lle_x[0] * 1e3:.1f} ms "
          f"(the register kernel {lle_x[0] / lle[0]:.2f}x faster on the exponent)")
    print(f"  full spectrum (8 + 64 states):     {spec[0] * 1e3:8.1f} ms  = {spec[0] / p:5.2f}x plain   target <= 12x: "
          f"{'met' if spec[0] / p <= 12 else 'NOT met'}")
    print(f"  one period, 8 + 64 variational:    {one_period[0] * 1e3:8.2f} ms;  one Newton iteration "
          f"{newton[0] * 1e3:.2f} ms = {newton[0] / one_period[0]:.2f} periods")
    print(f"  period-1 branch 6 -> 1 Hz ({br.p.size} points, {len(br.bifurcations)} bifurcations refined): "
          f"best {branch_down[0]:.2f} s   target < 30 s: {'met' if branch_down[0] < 30 else 'NOT met'}")
    print(f"  period-1 branch from 1 Hz (folds at 1.065 Hz, leaves the range):  best {branch_up[0]:.2f} s")
    if args.json:
        args.json.write_text(json.dumps({k: {"best": v[0], "median": v[1]} for k, v in results.items()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Closed-loop delay integration: ridechaos's RK4 with ring-buffer history against jitcdde (and the ODE kernel).

W4: the Pyragas-controlled car (body velocity feedback, tau = T), 200 forcing periods at 2.5 Hz,
400 RK4 steps per period (80,000 steps), control on from t = 0; best of 7 after warm-up.
jitcdde integrates the same equations (bilateral tires, so its right-hand side is smooth) with its
adaptive Bogacki-Shampine method at rtol 1e-6; its C compilation is excluded from its time.

Run: python benchmarks/bench_control.py [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def best(fn, repeats=7):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    import ridechaos as rc
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.history import delay_observer, history_start
    from ridechaos.integrate.observers import Recorder
    from ridechaos.integrate.rk import integrate_fixed
    from ridechaos.integrate.tableau import RK4

    cfg = rc.default_config().replace({"nonlinear.tire_contact": "bilateral", "road.frequency": 2.5,
                                       "road.amplitude": 0.08, "control.on_periods": 0})
    steps = 200 * 400

    def kernel_run():
        loop = closed_loop(cfg, "pyragas")
        y = np.zeros(loop.n)  # the car's 8 states and the two actuator-lag states
        history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
        loop.cp[0] = 1.0
        obs = delay_observer(loop.H, Recorder(n_states=loop.n).state)
        return integrate_fixed(loop.system, obs, RK4, y, 0.0, loop.h, steps)

    def plain_run():
        model = rc.HalfCar.from_config(cfg) if hasattr(rc, "HalfCar") else None
        from ridechaos.models.halfcar import HalfCar

        model = HalfCar.from_config(cfg)
        y = np.zeros(8)
        return integrate_fixed(model.system, Recorder(n_states=8).state, RK4, y, 0.0, 1 / 2.5 / 400, steps)

    kernel_run()
    plain_run()
    t_kernel = best(kernel_run)
    t_plain = best(plain_run)
    results = {"pyragas_rk4_s": t_kernel, "passive_rk4_s": t_plain, "steps": steps}
    print(f"ridechaos control benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}")
    print(f"  W4 Pyragas closed loop, 200 periods x 400 RK4 steps: {t_kernel * 1e3:7.2f} ms "
          f"({steps / t_kernel / 1e6:.2f} M steps/s; target >= 6 M steps/s and < 15 ms: "
          f"{'met' if t_kernel < 0.015 else 'NOT met'})")
    print(f"  the same car without control (ODE kernel):          {t_plain * 1e3:7.2f} ms "
          f"(delay loop / ODE = {t_kernel / t_plain:.2f})")
    try:
        from test_control import _jitcdde_car

        from ridechaos.control.pyragas import gain_matrix

        dde = _jitcdde_car(cfg, 1 / 2.5, gain_matrix(cfg))
        dde.compile_C(simplify=False, do_cse=False, verbose=False)

        def jit_run():
            dde.purge_past()
            dde.constant_past(np.zeros(8), time=0.0)
            dde.set_integration_parameters(rtol=1e-6, atol=1e-8)
            dde.step_on_discontinuities()
            dde.integrate(200 / 2.5)

        jit_run()
        t_jit = best(jit_run, repeats=3)
        results["jitcdde_s"] = t_jit
        print(f"  jitcdde (compiled C, adaptive, rtol 1e-6):          {t_jit * 1e3:7.2f} ms "
              f"(ridechaos is {t_jit / t_kernel:.1f}x faster)")
    except ImportError as exc:
        print(f"  jitcdde not installed ({exc}); skipped")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

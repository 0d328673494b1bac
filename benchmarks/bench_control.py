"""Closed-loop delay integration: ridechaos's RK4 with ring-buffer history against jitcdde (and the ODE kernel).

W4: the Pyragas-controlled car (body velocity feedback, tau = T), 200 forcing periods at 2.5 Hz,
400 RK4 steps per period (80,000 steps), control on from t = 0; best of 15 interleaved rounds after warm-up
(each round runs ridechaos, the ODE kernel and the C loop once).
The hand-written C loop (halfcar_rk4.c: halfcar_rk4_pyragas, gcc -O3) is the same loop written for the
special case tau = L h (direct reads at the grid stages, the Hermite midpoint at the mid stages); its
ratio to ridechaos is the machine-independent figure (the issue's 6 M steps/s against about 10 M for C:
0.6).  jitcdde integrates the same equations (bilateral tires, so its right-hand side is smooth) with its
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
sys.path.insert(0, str(HERE))


from bench_analysis import best as best_and_median  # noqa: E402
from bench_analysis import interleaved  # noqa: E402


def best(fn, repeats=7):
    return best_and_median(fn, repeats)[0]


def interleaved_best(fns, repeats=15):
    """Best time of each function over interleaved rounds (bench_analysis.interleaved)."""
    return [b for b, _ in interleaved(fns, repeats)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    import ridechaos as rc
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.history import delay_observer, history_start
    from ridechaos.integrate.observers import Recorder
    from ridechaos.integrate.registers import integrate_registers
    from ridechaos.integrate.rk import integrate_fixed
    from ridechaos.integrate.tableau import RK4

    cfg = rc.default_config().replace({"nonlinear.tire_contact": "bilateral", "road.frequency": 2.5,
                                       "road.amplitude": 0.08, "control.on_periods": 0})
    steps = 200 * 400

    def kernel_run(integrate=integrate_fixed, out=None):
        loop = closed_loop(cfg, "pyragas")
        y = np.zeros(loop.n)  # the car's 8 states (ideal actuators: no lag states)
        history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
        loop.cp[0] = 1.0
        obs = delay_observer(loop.H, Recorder(n_states=loop.n).state)
        st = integrate(loop.system, obs, RK4, y, 0.0, loop.h, steps)
        if out is not None:
            out[:] = y[:8]
        return st

    y_f = np.zeros(8)

    def fast_run():  # solver.trajectory = "fast": the loop in registers (control/register_loop.py)
        return kernel_run(integrate_registers, y_f)

    def plain_run():
        model = rc.HalfCar.from_config(cfg) if hasattr(rc, "HalfCar") else None
        from ridechaos.models.halfcar import HalfCar

        model = HalfCar.from_config(cfg)
        y = np.zeros(8)
        return integrate_fixed(model.system, Recorder(n_states=8).state, RK4, y, 0.0, 1 / 2.5 / 400, steps)

    import ctypes

    from bench_rk4 import OPT_CFLAGS, OPT_SOURCE, compile_c, pack_c_parameters

    from ridechaos.control.pyragas import gain_matrix

    dll = compile_c()
    dll.halfcar_rk4_pyragas.restype = ctypes.c_long
    dll.halfcar_rk4_pyragas.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                        ctypes.c_double, ctypes.c_long, ctypes.c_long, ctypes.c_void_p,
                                        ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p]
    p_c = pack_c_parameters(cfg)
    K_c = np.ascontiguousarray(gain_matrix(cfg).ravel())
    L = 400
    nbuf = 1 << (L + 2).bit_length()
    ybuf = np.zeros((nbuf, 8))
    fbuf = np.zeros((nbuf, 8))
    ymax = np.zeros(8)
    y_c = np.zeros(8)

    def c_run():
        y_c[:] = 0.0
        taken = dll.halfcar_rk4_pyragas(p_c.ctypes.data, K_c.ctypes.data, y_c.ctypes.data, 0.0, 1 / 2.5 / L, steps,
                                        L, ybuf.ctypes.data, fbuf.ctypes.data, nbuf, ymax.ctypes.data)
        assert taken == steps

    # issue 24's W4 peer: the same loop written for speed (halfcar_rk4_opt.c: FMA, 6 sincos, reciprocals)
    opt = compile_c(source=OPT_SOURCE, flags=OPT_CFLAGS)
    opt.halfcar_rk4_opt_pyragas.restype = ctypes.c_long
    opt.halfcar_rk4_opt_pyragas.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                            ctypes.c_long, ctypes.c_long, ctypes.c_long, ctypes.c_void_p,
                                            ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p]
    # beyond the peer: the same C with ridechaos's scalar sincos technique ported back (-DNEAR_SINCOS)
    near = compile_c("_near", ("-DNEAR_SINCOS",), source=OPT_SOURCE, flags=OPT_CFLAGS)
    for lib in (opt, near):
        lib.halfcar_rk4_opt_pyragas.restype = ctypes.c_long
        lib.halfcar_rk4_opt_pyragas.argtypes = opt.halfcar_rk4_opt_pyragas.argtypes
    y_o = np.zeros(8)
    y_n = np.zeros(8)

    def c_opt_run(lib=opt, y_out=y_o):
        y_out[:] = 0.0
        taken = lib.halfcar_rk4_opt_pyragas(p_c.ctypes.data, K_c.ctypes.data, y_out.ctypes.data, 1 / 2.5 / L, steps,
                                            0, L, ybuf.ctypes.data, fbuf.ctypes.data, nbuf, ymax.ctypes.data)
        assert taken == steps

    def c_near_run():
        c_opt_run(near, y_n)

    y_k = np.zeros(8)

    def kernel_final():
        loop = closed_loop(cfg, "pyragas")
        y = np.zeros(loop.n)
        history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
        loop.cp[0] = 1.0
        integrate_fixed(loop.system, delay_observer(loop.H, Recorder(n_states=loop.n).state), RK4, y, 0.0,
                        loop.h, steps)
        y_k[:] = y[:8]

    kernel_run()
    plain_run()
    c_run()
    kernel_final()
    c_opt_run()
    c_near_run()
    fast_run()
    scale = np.maximum(np.abs(y_c), 1e-6)
    diff = float(np.max(np.abs(y_k - y_c) / scale))
    diff_opt = float(np.max(np.abs(y_o - y_c) / scale))
    diff_fast = float(np.max(np.abs(y_f - y_c) / scale))
    diff_near = float(np.max(np.abs(y_n - y_c) / scale))
    if not diff < 1e-6:
        sys.exit(f"bench_control: ridechaos and the C loop disagree (relative {diff:.2e})")
    if not diff_fast < 1e-6:
        sys.exit(f"bench_control: the register loop and the C loop disagree (relative {diff_fast:.2e})")
    if not diff_near < 1e-6:
        sys.exit(f"bench_control: the C loop with the inline pitch sincos disagrees (relative {diff_near:.2e})")
    if not diff_opt < 1e-6:
        sys.exit(f"bench_control: the optimised and the reference C loops disagree (relative {diff_opt:.2e})")
    t_kernel, t_plain, t_c, t_opt, t_fast, t_near = interleaved_best([kernel_run, plain_run, c_run, c_opt_run,
                                                                      fast_run, c_near_run])
    results = {"pyragas_rk4_s": t_kernel, "passive_rk4_s": t_plain, "c_pyragas_rk4_s": t_c, "steps": steps,
               "c_final_state_relative_difference": diff, "c_opt_pyragas_rk4_s": t_opt,
               "c_opt_final_state_relative_difference": diff_opt, "pyragas_rk4_fast_s": t_fast,
               "fast_final_state_relative_difference": diff_fast, "c_near_pyragas_rk4_s": t_near,
               "c_near_final_state_relative_difference": diff_near}
    print(f"ridechaos control benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}")
    print(f"  W4 Pyragas closed loop, 200 periods x 400 RK4 steps: {t_kernel * 1e3:7.2f} ms "
          f"({steps / t_kernel / 1e6:.2f} M steps/s; target >= 6 M steps/s and < 15 ms: "
          f"{'met' if t_kernel < 0.015 else 'NOT met'})")
    print(f"  the same car without control (ODE kernel):          {t_plain * 1e3:7.2f} ms "
          f"(delay loop / ODE = {t_kernel / t_plain:.2f})")
    print(f"  hand-written C loop, tau = 400 h (gcc -O3):         {t_c * 1e3:7.2f} ms "
          f"({steps / t_c / 1e6:.2f} M steps/s; ridechaos / C speed = {t_c / t_kernel:.2f}, target 0.6; "
          f"final states agree to {diff:.1e})")
    print(f"  optimised C loop (FMA, 6 sincos; halfcar_rk4_opt.c):  {t_opt * 1e3:7.2f} ms "
          f"({steps / t_opt / 1e6:.2f} M steps/s; ridechaos / optimised C speed = {t_opt / t_kernel:.2f}, "
          f"issue 24's target 0.9; final state within {diff_opt:.1e} of the reference C)")
    print(f"  ridechaos, the loop in registers (trajectory = fast): {t_fast * 1e3:7.2f} ms "
          f"({steps / t_fast / 1e6:.2f} M steps/s; / optimised C speed = {t_opt / t_fast:.2f}, target 0.9; "
          f"final state within {diff_fast:.1e} of the reference C)")
    print(f"  optimised C + inline near-zero pitch sincos (-DNEAR_SINCOS): {t_near * 1e3:7.2f} ms "
          f"({steps / t_near / 1e6:.2f} M steps/s; the register loop / it = {t_near / t_fast:.2f}: the same technique "
          f"in C, beyond the issue's peer)")
    try:
        from test_control import _jitcdde_car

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

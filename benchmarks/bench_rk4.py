"""Speed of ridechaos's compiled RK4 kernel against a hand-written C loop and scipy.

Run from the repository root::

    python benchmarks/bench_rk4.py                    # table on stdout (well under a minute)
    python benchmarks/bench_rk4.py --json out.json    # the same figures as JSON
    python benchmarks/bench_rk4.py --repeats 15       # more repeats on a noisy machine

The problem: the nonlinear half car (Table-1 vehicle defaults, cubic suspension
stiffness kf2_cubic = kr2_cubic = 1e6 N/m^3, every other cubic coefficient 0,
bilateral tires) on the sine road f = 2.5 Hz, A = 0.08 m, alpha = pi/9, from
rest at the static equilibrium (y0 = 0), 200 forcing periods x 400 steps per
period = 80,000 fixed RK4 steps (80 s).

What is compared:

* ``ridechaos kernel``: :func:`ridechaos.integrate.rk.integrate_fixed` with the
  :func:`~ridechaos.integrate.observers.record` observer keeping the 201
  stroboscopic samples; ``+ window stats`` also keeps max |.| and RMS of the
  states over the last quarter; ``simulate()`` is :func:`ridechaos.simulate`
  on the exact kernel (``solver.trajectory = "exact"``) end to end
  (``keep_trajectory=False``; it also monitors the model outputs in the
  window), and ``simulate() kernel`` its own ``wall_time``.
* ``ridechaos fast kernel (registers)`` and ``simulate() fast``: the same with
  ``solver.trajectory = "fast"`` (the default) (:mod:`ridechaos.integrate.registers`: the
  state in registers, FMA, the inline sincos); checked against the C loop to
  1e-7 relative (it rounds otherwise), as the optimised C loop is.
* ``C loop``: ``halfcar_rk4.c`` next to this file, the same equations written
  the way a C programmer would (fused stage loops, stack buffers, the same
  sin/cos calls per stage: 8 sincos per step), built with ``gcc -O3
  -march=native -ffp-contract=off`` (no FMA contraction, as numba without
  fastmath) and called through ctypes.  Its parameters are packed here from
  the configuration and :func:`~ridechaos.models.halfcar.static_equilibrium`,
  independently of ridechaos's own packing.  ``C loop, rhs inlined`` is the
  same source with ``-DHALFCAR_INLINE_RHS``: gcc then shares the road's
  sin/cos between stages 2 and 3 (7 sincos per step), which a generic
  tableau loop cannot; it is shown for information, the reference is
  ``C loop``.
* ``C loop, optimised``: ``halfcar_rk4_opt.c``, the honest peer: the same
  model written for speed rather than for bit-for-bit agreement (FMA
  contraction on, the road's sincos once per distinct time and the rear road
  by angle addition, sincos(theta) once per stage: 6 sincos per step,
  reciprocals precomputed, rhs inlined), ``gcc -O3 -march=native
  -ffp-contract=fast``.  ``vs opt`` is its best time over the candidate's.
* ``scipy DOP853``: :func:`scipy.integrate.solve_ivp` (rtol 1e-8, atol 1e-10)
  on the model's compiled right-hand side (``HalfCar.derivative``), over the
  same 80 s; its speed is quoted as equivalent RK4 steps/s = 80,000 / wall time.

Correctness: the final states of every ridechaos variant must equal the C
loop's to 1e-9 (relative to each state's max |.| over the run), otherwise the
script exits with code 1; scipy's final state is printed (it agrees to ~1e-5).

Timing: every candidate runs ``--repeats`` times (>= 7), interleaved in a
rotating order so that the noise of a shared machine hits all alike; the table
gives the best and the median, steps/s from the best, and the speed relative
to the C loop (C time / candidate time).  Target: ridechaos kernel >= 0.8x the
C loop.
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
C_SOURCE = HERE / "halfcar_rk4.c"
BUILD_DIR = HERE / "_build"
CFLAGS = ["-O3", "-march=native", "-ffp-contract=off", "-shared", "-fPIC"]
#: The optimised scalar peer (halfcar_rk4_opt.c): FMA contraction allowed, 6 sincos per step.
OPT_SOURCE = HERE / "halfcar_rk4_opt.c"
OPT_CFLAGS = ["-O3", "-march=native", "-ffp-contract=fast", "-shared", "-fPIC"]
#: The SIMD limit of the ensemble (halfcar_rk4_simd.c: members in lanes, inline sincos), bench_ensemble.py.
SIMD_SOURCE = HERE / "halfcar_rk4_simd.c"
#: Its controlled form (halfcar_rk4_simd_pyragas.c: Pyragas, each block's ring in lanes), bench_controlled_ensemble.py.
SIMD_PYRAGAS_SOURCE = HERE / "halfcar_rk4_simd_pyragas.c"
#: -fno-trapping-math lets gcc vectorise floor() (FP exception flags are not observed; NaN and inf keep their
#: IEEE meaning, unlike -ffast-math)
SIMD_CFLAGS = [*OPT_CFLAGS, "-fno-trapping-math"]
#: Row of the optimised scalar peer.
C_OPTIMISED = "C loop, optimised (FMA, 6 sincos)"
#: The same with ridechaos's scalar sincos technique ported back (halfcar_rk4_opt.c, -DNEAR_SINCOS): beyond the
#: issue's peer, the bar if C took the same step.
C_OPTIMISED_NEAR = "C loop, optimised + inline near-zero pitch sincos"
FAST_KERNEL = "ridechaos fast kernel (registers)"
FAST_SIMULATE = "ridechaos simulate() fast"
#: Its final state agrees with the reference loop to this (relative to each state's max |.|): FMA and the
#: shared sincos change the rounding, not the trajectory of this periodic case.
OPT_TOLERANCE = 1e-7

PERIODS = 200
STEPS_PER_PERIOD = 400
NSTEPS = PERIODS * STEPS_PER_PERIOD
CUBIC = 1e6  # kf2_cubic = kr2_cubic [N/m^3]
#: Final states of the C loop and ridechaos must agree to this (relative to each state's max |.|).
C_TOLERANCE = 1e-9
#: Expected agreement of scipy's adaptive DOP853 with fixed-step RK4 (informational).
SCIPY_TOLERANCE = 1e-5
#: Row of the C reference loop (the denominator of "vs C").
C_REFERENCE = "C loop (gcc -O3)"
#: Order of the C loops' parameter vector (enum P_* in halfcar_params.h).
C_PARAMS = ("mb", "J", "mf", "mr", "kf2", "kr2", "kf1", "kr1", "cf2", "cr2", "cf1", "cr1", "lf", "lr", "g",
            "kf2_cubic", "kr2_cubic", "cf2_cubic", "cr2_cubic", "kf1_cubic", "kr1_cubic", "n_min",
            "xs_f", "xs_r", "zs_f", "zs_r", "amp", "omega", "cos_alpha", "sin_alpha")


# --------------------------------------------------------------------------- setup

def build_config():
    import ridechaos

    cfg = ridechaos.default_config().replace({"nonlinear.kf2_cubic": CUBIC, "nonlinear.kr2_cubic": CUBIC,
                                              "nonlinear.tire_contact": "bilateral", "nonlinear.cf2_cubic": 0.0,
                                              "nonlinear.cr2_cubic": 0.0, "nonlinear.kf1_cubic": 0.0,
                                              "nonlinear.kr1_cubic": 0.0})
    r, nl = cfg.road, cfg.nonlinear
    expected = {"road.kind": (r.kind, "sine"), "road.frequency": (r.frequency, 2.5),
                "road.amplitude": (r.amplitude, 0.08), "road.phase": (r.phase, math.pi / 9),
                "nonlinear.tire_contact": (nl.tire_contact, "bilateral"),
                "solver.steps_per_period": (cfg.solver.steps_per_period, STEPS_PER_PERIOD)}
    for key, (got, want) in expected.items():
        ok = math.isclose(got, want, rel_tol=1e-12) if isinstance(want, float) else got == want
        if not ok:
            sys.exit(f"bench_rk4: default {key} = {got!r}, the benchmark assumes {want!r}")
    return cfg


def pack_c_parameters(cfg) -> np.ndarray:
    """The C loop's parameter vector, from the configuration (not from ridechaos's packed ``p``)."""
    from ridechaos.models.halfcar import static_equilibrium

    v, nl, r = cfg.vehicle, cfg.nonlinear, cfg.road
    st = static_equilibrium(cfg)
    values = {name: getattr(v, name) for name in C_PARAMS[:15]}
    values |= {name: getattr(nl, name) for name in C_PARAMS[15:21]}
    values["n_min"] = 0.0 if nl.tire_contact == "unilateral" else -math.inf
    values |= {"xs_f": st.suspension_deflection_f, "xs_r": st.suspension_deflection_r,
               "zs_f": st.tire_deflection_f, "zs_r": st.tire_deflection_r}
    values |= {"amp": r.amplitude, "omega": 2 * math.pi * r.frequency, "cos_alpha": math.cos(r.phase),
               "sin_alpha": math.sin(r.phase)}
    return np.array([values[name] for name in C_PARAMS], dtype=np.float64)


def compile_c(variant: str = "", defines: tuple[str, ...] = (), source: Path = C_SOURCE,
              flags: list[str] | None = None) -> ctypes.CDLL:
    """Build ``source`` (default halfcar_rk4.c, with CFLAGS) into benchmarks/_build/ (rebuilt when the source
    or flags change)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        sys.exit("bench_rk4: gcc not found")
    BUILD_DIR.mkdir(exist_ok=True)
    lib = BUILD_DIR / f"{source.stem}{variant}.so"
    stamp = BUILD_DIR / f"{source.stem}{variant}.flags"
    cflags = [*(CFLAGS if flags is None else flags), *defines]
    text = " ".join(cflags)
    fresh = (lib.exists() and stamp.exists() and stamp.read_text() == text
             and lib.stat().st_mtime >= max(source.stat().st_mtime, *((HERE / h).stat().st_mtime
                                                      for h in ("halfcar_params.h", "near_sincos.h", "simd_lanes.h"))))
    if not fresh:
        subprocess.run([gcc, *cflags, str(source), "-o", str(lib), "-lm"], check=True)
        stamp.write_text(text)
    dll = ctypes.CDLL(str(lib))
    fn = getattr(dll, source.stem, None)  # halfcar_rk4 or halfcar_rk4_opt (the SIMD source has only an ensemble)
    if fn is not None:
        fn.restype = ctypes.c_long
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_long,
                       ctypes.c_void_p]
        dll.halfcar_rk4 = fn  # the candidates call every build by this name
    return dll


# --------------------------------------------------------------------------- candidates
# Each candidate is a callable returning (seconds, final state); only the integration is timed,
# except for simulate(), which is timed end to end.

def make_candidates(cfg):
    import ridechaos
    from ridechaos.integrate.observers import Recorder
    from ridechaos.integrate.registers import integrate_registers
    from ridechaos.integrate.rk import integrate_fixed
    from ridechaos.integrate.tableau import RK4
    from ridechaos.models.halfcar import HalfCar
    from scipy.integrate import solve_ivp

    model = HalfCar.from_config(cfg)
    T = model.road.period
    h = T / STEPS_PER_PERIOD
    window = (0.75 * PERIODS * T, PERIODS * T)
    info = {"period_s": T, "step_s": h, "t_end_s": NSTEPS * h}

    def kernel(win, integrate=integrate_fixed):
        def run():
            rec = Recorder(n_states=8, n_monitor=0, strobe_t0=0.0, strobe_period=T, strobe_count=PERIODS + 1,
                           window=win)  # fresh every repeat: its counters are stateful
            y = np.zeros(8)
            start = time.perf_counter()
            status = integrate(model.system, rec.state, RK4, y, 0.0, h, NSTEPS)
            wall = time.perf_counter() - start
            if not status.success or status.steps != NSTEPS:
                sys.exit(f"bench_rk4: ridechaos kernel failed: {status}")
            if rec.strobe()[0].size != PERIODS + 1:
                sys.exit(f"bench_rk4: expected {PERIODS + 1} stroboscopic samples, got {rec.strobe()[0].size}")
            return wall, y
        return run

    sim_kernel_times = []

    exact_cfg = cfg.replace({"solver.trajectory": "exact"})

    def simulate(c=exact_cfg, kernel_times=sim_kernel_times):
        start = time.perf_counter()
        res = ridechaos.simulate(c, periods=PERIODS, keep_trajectory=False)
        wall = time.perf_counter() - start
        if not res.success or res.status.steps != NSTEPS:
            sys.exit(f"bench_rk4: simulate failed: {res.message}")
        kernel_times.append(res.wall_time)
        return wall, res.strobe_states[-1].copy()  # the last strobe sample is the final step end

    fast_cfg = cfg.replace({"solver.trajectory": "fast"})
    fast_kernel_times = []

    p_c = pack_c_parameters(cfg)
    ymax_c = np.zeros(8)  # max |y_m| over the run, written by the C loop

    def c_loop(dll):
        def run():
            y = np.zeros(8)
            start = time.perf_counter()
            steps = dll.halfcar_rk4(p_c.ctypes.data, y.ctypes.data, 0.0, h, NSTEPS, ymax_c.ctypes.data)
            wall = time.perf_counter() - start
            if steps != NSTEPS:
                sys.exit(f"bench_rk4: C loop became non-finite after {steps} steps")
            return wall, y
        return run

    scipy_nfev = []

    def scipy_dop853():
        start = time.perf_counter()
        sol = solve_ivp(lambda t, y: model.derivative(y, t), (0.0, NSTEPS * h), np.zeros(8), method="DOP853",
                        rtol=1e-8, atol=1e-10)
        wall = time.perf_counter() - start
        if not sol.success:
            sys.exit(f"bench_rk4: solve_ivp failed: {sol.message}")
        scipy_nfev.append((int(sol.nfev), int(sol.t.size - 1)))
        return wall, sol.y[:, -1].copy()

    jit = jitcode_candidate(p_c, NSTEPS * h)
    candidates = {
        C_REFERENCE: c_loop(compile_c()),
        "C loop, rhs inlined (7 sincos)": c_loop(compile_c("_inline", ("-DHALFCAR_INLINE_RHS",))),
        C_OPTIMISED: c_loop(compile_c(source=OPT_SOURCE, flags=OPT_CFLAGS)),
        C_OPTIMISED_NEAR: c_loop(compile_c("_near", ("-DNEAR_SINCOS",), source=OPT_SOURCE, flags=OPT_CFLAGS)),
        "ridechaos kernel": kernel(None),
        "ridechaos kernel + window stats": kernel(window),
        "ridechaos simulate()": simulate,
        FAST_KERNEL: kernel(None, integrate_registers),
        FAST_KERNEL + " + window stats": kernel(window, integrate_registers),
        FAST_SIMULATE: lambda: simulate(fast_cfg, fast_kernel_times),
        "scipy DOP853 (compiled rhs)": scipy_dop853,
    }
    if jit is not None:
        candidates["jitcode dop853 (C rhs)"] = jit
    extras = {"sim_kernel_times": sim_kernel_times, "fast_kernel_times": fast_kernel_times, "scipy_nfev": scipy_nfev,
              "ymax_c": ymax_c}
    return candidates, extras, info


def jitcode_candidate(p_c: np.ndarray, t_end: float):
    """jitcode (Ansmann, Chaos 28 (2018) 043116): the same equations as symengine expressions, compiled to C
    by jitcode (compile time excluded), integrated by its dop853 (rtol 1e-8, atol 1e-10) over the run.
    None when jitcode is not installed (``pip install ".[bench]"``)."""
    try:
        import symengine as se
        from jitcode import UnsuccessfulIntegration, jitcode, t, y
    except ImportError:
        return None
    P = dict(zip(C_PARAMS, map(float, p_c)))
    if math.isfinite(P["n_min"]):
        return None  # the benchmark's bilateral tires: no contact clamp to express
    wt = P["omega"] * t
    s, c = se.sin(wt), se.cos(wt)
    zf, zr = P["amp"] * s, P["amp"] * (s * P["cos_alpha"] + c * P["sin_alpha"])
    dzf = P["amp"] * P["omega"] * c
    dzr = P["amp"] * P["omega"] * (c * P["cos_alpha"] - s * P["sin_alpha"])
    sth, cth = se.sin(y(1)), se.cos(y(1))
    lf, lr = P["lf"], P["lr"]
    xf, xr = P["xs_f"] + y(0) - y(2) - lf * sth, P["xs_r"] + y(0) - y(3) + lr * sth
    vf, vr = y(4) - y(6) - lf * cth * y(5), y(4) - y(7) + lr * cth * y(5)
    ff = (P["kf2"] + P["kf2_cubic"] * xf**2) * xf + (P["cf2"] + P["cf2_cubic"] * vf**2) * vf
    fr = (P["kr2"] + P["kr2_cubic"] * xr**2) * xr + (P["cr2"] + P["cr2_cubic"] * vr**2) * vr
    zetf, zetr = P["zs_f"] + y(2) - zf, P["zs_r"] + y(3) - zr
    nf = -((P["kf1"] + P["kf1_cubic"] * zetf**2) * zetf + P["cf1"] * (y(6) - dzf))
    nr = -((P["kr1"] + P["kr1_cubic"] * zetr**2) * zetr + P["cr1"] * (y(7) - dzr))
    g = P["g"]
    f = [y(4), y(5), y(6), y(7), -(ff + fr) / P["mb"] - g, (ff * lf - fr * lr) * cth / P["J"],
         (ff + nf) / P["mf"] - g, (fr + nr) / P["mr"] - g]
    ode = jitcode(f, verbose=False)
    start = time.perf_counter()
    ode.compile_C(extra_compile_args=["-O3"])
    JITCODE_COMPILE_S.append(time.perf_counter() - start)

    def run():
        ode.set_integrator("dop853", rtol=1e-8, atol=1e-10, nsteps=10**8)
        ode.set_initial_value(np.zeros(8), 0.0)
        start = time.perf_counter()
        try:
            yend = ode.integrate(t_end)
        except UnsuccessfulIntegration as exc:
            sys.exit(f"bench_rk4: jitcode failed: {exc}")
        wall = time.perf_counter() - start
        return wall, np.asarray(yend).copy()
    return run


JITCODE_COMPILE_S: list = []


# --------------------------------------------------------------------------- machine

def machine_info() -> dict:
    import numba
    import scipy

    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True, check=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        gcc = "unavailable"
    try:
        import ridechaos
        version = ridechaos.__version__
    except Exception:  # noqa: BLE001 - informational only
        version = "?"
    return {"date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "uname": " ".join(platform.uname()), "processor": platform.processor(), "cpu_model": cpu,
            "cpu_count": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "scipy": scipy.__version__, "ridechaos": version, "gcc": gcc,
            "cflags": " ".join(CFLAGS)}


# --------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON to PATH")
    ap.add_argument("--repeats", type=int, default=9, help="timed runs of every candidate (>= 7, default 9)")
    opts = ap.parse_args(argv)
    if opts.repeats < 7:
        ap.error("--repeats must be >= 7")

    cfg = build_config()
    candidates, extras, info = make_candidates(cfg)
    names = list(candidates)

    # Warm-up: numba compilation (or cache load), the C build, scipy's first import paths.
    finals = {name: fn()[1] for name, fn in candidates.items()}
    extras["sim_kernel_times"].clear()
    extras["fast_kernel_times"].clear()

    times = {name: [] for name in names}
    for r in range(opts.repeats):
        order = names[r % len(names):] + names[:r % len(names)]  # rotate who goes first
        for name in order:
            wall, y = candidates[name]()
            times[name].append(wall)
            finals[name] = y
    times["ridechaos simulate() kernel"] = list(extras["sim_kernel_times"])  # same runs as simulate()
    times[FAST_SIMULATE + " kernel"] = list(extras["fast_kernel_times"])

    # Cross-check of the final states against the C loop.
    c_name = C_REFERENCE
    y_c = finals[c_name]
    scale = np.maximum(extras["ymax_c"], np.finfo(float).tiny)  # max |y_m| over the run, per state
    check = {}
    failed = False
    for name, y in finals.items():
        if name == c_name:
            continue
        diff = np.abs(y - y_c)
        rel = float(np.max(diff / scale))
        adaptive = name.startswith(("scipy", "jitcode"))
        fast = name in (C_OPTIMISED, C_OPTIMISED_NEAR) or name.startswith((FAST_KERNEL, FAST_SIMULATE))
        tol = SCIPY_TOLERANCE if adaptive else (OPT_TOLERANCE if fast else C_TOLERANCE)
        ok = rel <= tol
        failed |= not ok and not adaptive
        check[name] = {"max_abs_diff": float(diff.max()), "max_rel_diff": rel, "tolerance": tol, "ok": ok}

    # Table.
    best_c = min(times[c_name])
    best_opt = min(times[C_OPTIMISED])
    rows = []
    order = [n for n in names if not n.startswith(("scipy", "jitcode"))]
    order.insert(order.index("ridechaos simulate()") + 1, "ridechaos simulate() kernel")
    order.insert(order.index(FAST_SIMULATE) + 1, FAST_SIMULATE + " kernel")
    for name in order + [n for n in names if n.startswith(("scipy", "jitcode"))]:
        ts = times[name]
        best = min(ts)
        rows.append({"name": name, "best_s": best, "median_s": statistics.median(ts),
                     "msteps_per_s": NSTEPS / best / 1e6, "speed_vs_c": best_c / best,
                     "speed_vs_optimised_c": best_opt / best, "repeats": len(ts)})

    mach = machine_info()
    print(f"ridechaos RK4 benchmark  {mach['date']}")
    print(f"  cpu      {mach['cpu_model']} ({mach['cpu_count']} logical), processor={mach['processor']!r}")
    print(f"  uname    {mach['uname']}")
    print(f"  python {mach['python']}  numpy {mach['numpy']}  numba {mach['numba']}  scipy {mach['scipy']}  "
          f"ridechaos {mach['ridechaos']}")
    print(f"  gcc      {mach['gcc']}  [{mach['cflags']} -lm]")
    print(f"  problem  half car, kf2c = kr2c = {CUBIC:g} N/m^3, bilateral tires, sine road f = "
          f"{cfg.road.frequency:g} Hz, A = {cfg.road.amplitude:g} m, alpha = {cfg.road.phase:.6g} rad;")
    print(f"           {PERIODS} periods x {STEPS_PER_PERIOD} steps = {NSTEPS} RK4 steps, h = {info['step_s']:.6g} s, "
          f"t_end = {info['t_end_s']:.6g} s; best/median of {opts.repeats} interleaved repeats")
    print()
    width = max(len(r["name"]) for r in rows)
    print(f"  {'candidate':<{width}}  {'best [ms]':>10}  {'median [ms]':>11}  {'Msteps/s':>9}  {'vs C':>6}  {'vs opt':>6}")
    for r in rows:
        print(f"  {r['name']:<{width}}  {1e3 * r['best_s']:10.2f}  {1e3 * r['median_s']:11.2f}  "
              f"{r['msteps_per_s']:9.3f}  {r['speed_vs_c']:5.2f}x  {r['speed_vs_optimised_c']:5.2f}x")
    nfev, nsteps_scipy = extras["scipy_nfev"][-1]
    print(f"  (vs C = C best time / candidate best time; scipy: {nsteps_scipy} adaptive steps, {nfev} rhs "
          f"evaluations, Msteps/s counted as {NSTEPS} equivalent RK4 steps; RK4 makes {4 * NSTEPS} rhs evaluations)")
    print()
    print("  final state vs the C loop (|diff| relative to each state's max |.| over the run):")
    for name, c in check.items():
        verdict = "ok" if c["ok"] else ("FAIL" if not name.startswith(("scipy", "jitcode")) else "above expectation")
        print(f"    {name:<{width}}  max |diff| {c['max_abs_diff']:.3e}  relative {c['max_rel_diff']:.3e}  "
              f"(tol {c['tolerance']:.0e}) {verdict}")
    target = next(r for r in rows if r["name"] == "ridechaos kernel")["speed_vs_c"]
    print(f"\n  target: ridechaos kernel >= 0.80x the C loop: {target:.2f}x "
          f"{'met' if target >= 0.8 else 'NOT met'}")
    fast = {r["name"]: r["speed_vs_optimised_c"] for r in rows}
    print(f"  target (issue 24): one trajectory >= 0.90x the optimised scalar C: fast kernel {fast[FAST_KERNEL]:.2f}x, "
          f"simulate() fast end to end {fast[FAST_SIMULATE]:.2f}x (its kernel {fast[FAST_SIMULATE + ' kernel']:.2f}x)")
    best_near = min(times[C_OPTIMISED_NEAR])
    near = {r["name"]: best_near / r["best_s"] for r in rows}
    print(f"  against the C loop with the same sincos technique ({C_OPTIMISED_NEAR}): fast kernel "
          f"{near[FAST_KERNEL]:.2f}x, simulate() fast {near[FAST_SIMULATE]:.2f}x")
    for r in rows:
        r["speed_vs_optimised_c_near"] = best_near / r["best_s"]

    if opts.json:
        payload = {"machine": mach, "problem": {"periods": PERIODS, "steps_per_period": STEPS_PER_PERIOD,
                                                "nsteps": NSTEPS, "kf2_cubic": CUBIC, "kr2_cubic": CUBIC,
                                                "frequency_hz": cfg.road.frequency, "amplitude_m": cfg.road.amplitude,
                                                "phase_rad": cfg.road.phase, **info},
                   "repeats": opts.repeats, "results": rows, "times_s": times,
                   "scipy": {"nfev": nfev, "steps": nsteps_scipy, "rtol": 1e-8, "atol": 1e-10},
                   "cross_check": check, "final_state_c": y_c.tolist(), "target_met": target >= 0.8,
                   "cross_check_passed": not failed}
        Path(opts.json).write_text(json.dumps(payload, indent=2) + "\n")
        print(f"  wrote {opts.json}")
    if failed:
        print("\nbench_rk4: FAIL: ridechaos and the C loop disagree beyond 1e-9", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The register kernel (``solver.trajectory = "fast"``, ridechaos.integrate.registers) against the scalar
reference kernel.

The contract (issue 24, item 5; the lanes' contract, tests/test_lanes.py): a regular (non-chaotic) run agrees
with the reference to 1e-12 relative per state over the run (the two round differently: FMA, the inline
sincos, the RK4 sum's order, reciprocal masses); failures are reported with the same codes; a run in pieces
equals one call bit for bit; without a register form or with another tableau the reference runs.
"""

from __future__ import annotations

import numpy as np
import pytest

import ridechaos
from ridechaos.config import Config, ConfigError
from ridechaos.control.common import CL_OUTPUT_NAMES as CL
from ridechaos.integrate import pieces
from ridechaos.integrate.observers import Recorder
from ridechaos.integrate.registers import integrate_registers, registers_of
from ridechaos.integrate.rk import STATUS_NONFINITE, integrate_fixed
from ridechaos.integrate.tableau import get_tableau
from ridechaos.models.halfcar import HalfCar

#: the accuracy contract of the fast kernels on regular runs (issue 24), relative to each state's max |.|
TOL = 1e-12


def _pair(overrides: dict, **kw):
    base = Config().replace(overrides)
    exact = ridechaos.simulate(base.replace({"solver.trajectory": "exact"}), **kw)
    fast = ridechaos.simulate(base.replace({"solver.trajectory": "fast"}), **kw)
    return exact, fast


def _rel(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(scale, 1e-300)))


@pytest.mark.parametrize("overrides", [
    {"road.frequency": 1.5},                                                       # below the jump, period 1
    {"road.frequency": 8.0, "road.amplitude": 0.02},                               # above the wheel hop
    {"road.frequency": 8.0, "road.amplitude": 0.05, "stops.enabled": True},        # on the bump stops (variant 1)
], ids=["1.5Hz", "8Hz", "stops"])
def test_a_regular_run_agrees_with_the_reference_to_1e_12(overrides):
    exact, fast = _pair(overrides, periods=60, output_stride=5)
    assert exact.success and fast.success
    if overrides.get("stops.enabled"):
        assert exact.max_abs["jounce_stop_force_f"] > 1e3  # the case is on its stops
    scale = np.max(np.abs(exact.states), axis=0)
    assert _rel(fast.states, exact.states, scale) <= TOL
    assert _rel(fast.strobe_states, exact.strobe_states, scale) <= TOL
    assert np.array_equal(fast.time, exact.time) and np.array_equal(fast.strobe_time, exact.strobe_time)
    # window statistics: relative to the largest channel of the same unit (a stop force grazing its stop, a few N
    # against kN, is a difference of nearly equal lengths and carries their rounding, amplified)
    force = max(v for k, v in exact.max_abs.items() if "force" in k)
    for name in exact.max_abs:
        unit = force if "force" in name else exact.max_abs[name]
        assert fast.max_abs[name] == pytest.approx(exact.max_abs[name], rel=TOL, abs=TOL * unit)
        assert fast.rms[name] == pytest.approx(exact.rms[name], rel=TOL, abs=TOL * unit)
    assert fast.liftoff_fraction == exact.liftoff_fraction
    # it is a different rounding, not the same code: the two are not bit for bit
    assert not np.array_equal(fast.states, exact.states)


def test_the_stops_are_in_the_fast_right_hand_side():
    """Variant 1 (stops on) is a compiled constant: a run on the stops differs from the same run without them."""
    base = Config().replace({"road.frequency": 8.0, "road.amplitude": 0.05, "solver.trajectory": "fast"})
    on = ridechaos.simulate(base.replace({"stops.enabled": True}), periods=30, keep_trajectory=False)
    off = ridechaos.simulate(base, periods=30, keep_trajectory=False)
    assert on.max_abs["jounce_stop_force_f"] > 1e3
    assert on.max_abs["suspension_deflection_f"] < 0.98 * off.max_abs["suspension_deflection_f"]


@pytest.mark.slow  # a kernel of its own (about 10 s of compile)
def test_a_road_without_a_register_form_uses_its_scalar_form():
    """The bump road has no register form: the kernel evaluates its scalar ``evaluate`` (same values)."""
    exact, fast = _pair({"road.kind": "bump"}, duration=3.0, output_stride=10)
    assert exact.success and fast.success
    scale = np.max(np.abs(exact.states), axis=0)
    assert _rel(fast.states, exact.states, scale) <= TOL


def test_a_run_in_pieces_equals_one_call_bit_for_bit():
    model = HalfCar.from_config(Config().replace({"road.frequency": 4.2}))
    T = model.road.period
    h, n = T / 400, 400 * 30
    rk4 = get_tableau("rk4")

    def recorder():
        return Recorder(n_states=8, n_monitor=len(model.output_names), strobe_t0=0.0, strobe_period=T,
                        strobe_count=31, window=(10 * T, 30 * T), bound=1e3)

    r1, y1 = recorder(), np.zeros(8)
    assert integrate_registers(model.system, r1.state, rk4, y1, 0.0, h, n).success
    r2, y2 = recorder(), np.zeros(8)
    run = pieces.Resumable(None, "", 2.0)
    seg = run.segment("t", model.system, r2.state, y2)
    st = pieces.run_fixed(seg, rk4, 0.0, h, n, run, integrate=integrate_registers, first_steps=777, min_steps=311,
                          max_steps=1234)
    assert st.success and st.steps == n
    assert np.array_equal(y1, y2)
    assert np.array_equal(r1.strobe()[1], r2.strobe()[1])
    for k, v in r1.window_stats().items():
        assert np.array_equal(v, r2.window_stats()[k])


def test_another_tableau_runs_the_reference_kernel():
    """The register kernel is classical RK4: a tableau it is not (here a 3/8-rule RK4 built for the test) runs
    the reference kernel, bit for bit; the classical one runs the register kernel (close, not equal)."""
    from ridechaos.integrate.tableau import RK4, ButcherTableau, _hermite_P

    model = HalfCar.from_config(Config().replace({"road.frequency": 4.2}))
    h = model.road.period / 400
    assert registers_of(model.system[0]) is not None
    A = np.array([[0, 0, 0, 0], [1 / 3, 0, 0, 0], [-1 / 3, 1, 0, 0], [1, -1, 1, 0]], dtype=float)
    b = np.array([1 / 8, 3 / 8, 3 / 8, 1 / 8])
    c = np.array([0, 1 / 3, 2 / 3, 1])
    rule38 = ButcherTableau("rk4_38", order=4, c=c, A=A, b=b, P=_hermite_P(b))
    for tab, same in ((rule38, True), (RK4, False)):
        ya, yb = np.zeros(8), np.zeros(8)
        integrate_fixed(model.system, Recorder(n_states=8).state, tab, ya, 0.0, h, 2000)
        integrate_registers(model.system, Recorder(n_states=8).state, tab, yb, 0.0, h, 2000)
        assert np.array_equal(ya, yb) == same
        assert np.allclose(ya, yb, rtol=0, atol=1e-12)


def test_a_non_finite_state_is_reported_not_returned():
    model = HalfCar.from_config(Config().replace({"road.frequency": 4.2}))
    y = np.zeros(8)
    y[1] = np.nan
    st = integrate_registers(model.system, Recorder(n_states=8).state, get_tableau("rk4"), y, 0.0, 1e-3, 100)
    assert st.code == STATUS_NONFINITE and st.steps == 1 and not st.success


def test_a_diverging_run_stops_with_the_reference_code():
    """The divergence bound is the observer's: the fast run stops where the reference does, flagged."""
    cfg = Config().replace({"road.frequency": 4.2, "solver.divergence_bound": 0.05})
    exact, fast = (ridechaos.simulate(cfg.replace({"solver.trajectory": k}), periods=20, keep_trajectory=False)
                   for k in ("exact", "fast"))
    assert not exact.success and not fast.success
    assert fast.status.code == exact.status.code and fast.status.steps == exact.status.steps


def test_a_sweep_in_registers_finds_the_reference_jump():
    """The up/down sweep with the fast kernel, 2-6 Hz: the same jumps; the same stroboscopic period on every
    value whose period repeats at least four times in the 20 recorded periods (1 to 5), and on the period-1
    values the same response to 1e-9 (the sweep carries each value's state to the next).  Where the reference
    finds no period up to 8, or one seen fewer than four times, the fast kernel must find the same kind: the
    two kernels' ulp-level differences grow there as between any two correct integrators, and within 20
    periods a period-7 orbit and chaos trade places (seen on 2026-12-24 at 3 Hz, up, when the fast kernel's
    sine changed by 1 ulp on 2 % of its arguments); where both find the same period the responses agree to
    1e-3 (measured 5e-5)."""
    from ridechaos.analysis.sweep import sweep

    base = Config().replace({"sweep.fmin": 2.0, "sweep.fmax": 6.0, "sweep.num": 9, "sweep.transient_periods": 100,
                             "sweep.record_periods": 20})
    a = sweep(base.replace({"solver.trajectory": "exact"}))
    b = sweep(base.replace({"solver.trajectory": "fast"}))
    assert (a.period > 0).sum() >= 8
    robust = (a.period >= 1) & (a.period <= 5)  # seen at least four times in the 20 recorded periods
    assert robust.sum() >= 8 and np.array_equal(a.period[robust], b.period[robust])
    assert np.all((b.period[~robust] == 0) | (b.period[~robust] >= 6))
    assert [(j.f_low, j.f_high) for j in a.jumps] == [(j.f_low, j.f_high) for j in b.jumps] and a.jumps
    one = a.period == 1
    assert one.any() and np.allclose(a.max_abs[one], b.max_abs[one], rtol=1e-9, atol=0)
    same = (a.period > 0) & (a.period == b.period)
    assert np.allclose(a.max_abs[same], b.max_abs[same], rtol=1e-3, atol=0)


def test_the_key_is_checked():
    with pytest.raises(ConfigError, match="solver.trajectory"):
        Config().replace({"solver.trajectory": "quick"})


def test_a_user_road_keeps_the_kernel_out_of_the_disk_cache():
    """A user's road register form is not part of any tag's hash: a system carrying a user tag anywhere (here
    its road) must get the uncached kernel, the package's own the cached one."""
    from numba import njit

    from ridechaos.integrate.plugins import register_road
    from ridechaos.integrate.registers import _package_only

    @njit(inline="always")
    def flat(t, rp):
        return 0.0, 0.0, 0.0, 0.0

    spec = register_road("test_flat_registers", flat)
    model = HalfCar.from_config(Config())
    assert _package_only(model.system)
    user = (model.system[0], model.system[1], (spec.tag, np.zeros(1)))
    assert not _package_only(user)


# --- the closed loop in registers (control/register_loop.py) -------------------------------------------------

def _controlled(overrides: dict, controller: str = "pyragas"):
    from ridechaos.control.closedloop import simulate_controlled

    base = Config().replace(overrides)
    return [simulate_controlled(base.replace({"solver.trajectory": k}), controller, metrics=False)
            for k in ("exact", "fast")]


def test_the_pyragas_loop_in_registers_reaches_the_reference_orbit():
    """Pyragas (body signals) on the chaotic 4.2 Hz car, 20 periods uncontrolled and 60 controlled: the two
    kernels end on the same stabilised orbit to 1e-10 (measured 4e-15) with the same forces."""
    exact, fast = _controlled({"road.frequency": 4.2, "control.on_periods": 20, "control.periods": 60})
    assert exact.success and fast.success and np.array_equal(exact.t, fast.t)
    scale = np.max(np.abs(exact.y[:, :8]), axis=0)
    assert _rel(fast.y[-400:, :8], exact.y[-400:, :8], scale) <= 1e-10
    u = [CL.index("u_f"), CL.index("u_r")]
    fmax = np.max(np.abs(exact.outputs[:, u]))
    assert np.max(np.abs(fast.outputs[:, u] - exact.outputs[:, u])) <= 1e-9 * fmax
    assert not np.array_equal(fast.y, exact.y)  # the register kernel ran


def test_the_suspension_law_saturated_on_the_stops_agrees_to_1e_12():
    """Suspension signals, a saturated actuator and the bump stops (variant 1), on a regular car (8 Hz,
    0.05 m): the whole run, uncontrolled and controlled, within 1e-12 per state."""
    exact, fast = _controlled({"road.frequency": 8.0, "road.amplitude": 0.05, "stops.enabled": True,
                               "control.pyragas_signals": "suspension", "control.force_limit": 200.0,
                               "control.on_periods": 5, "control.periods": 20})
    assert exact.success and fast.success
    assert np.max(np.abs(exact.outputs[:, CL.index("u_cmd_f")])) > 200.0  # the saturation acted
    scale = np.max(np.abs(exact.y[:, :8]), axis=0)
    assert _rel(fast.y[:, :8], exact.y[:, :8], scale) <= TOL


@pytest.mark.parametrize("controller", [pytest.param("skyhook", marks=pytest.mark.slow),
                                        pytest.param("groundhook", marks=pytest.mark.slow),
                                        pytest.param("lqr", marks=pytest.mark.slow),
                                        pytest.param("passive", marks=pytest.mark.slow)])
def test_the_laws_without_delay_in_registers_agree_to_1e_12(controller):
    """The register laws that read no delayed state, on a regular car on its stops (8 Hz, 0.05 m), 3 periods
    off and 10 on: the whole run within 1e-12 per state, with the same forces."""
    exact, fast = _controlled({"road.frequency": 8.0, "road.amplitude": 0.05, "stops.enabled": True,
                               "control.on_periods": 3, "control.periods": 10}, controller)
    assert exact.success and fast.success
    scale = np.max(np.abs(exact.y[:, :8]), axis=0)
    assert _rel(fast.y[:, :8], exact.y[:, :8], scale) <= TOL
    u = [CL.index("u_f"), CL.index("u_r")]
    fmax = max(np.max(np.abs(exact.outputs[:, u])), 1.0)
    assert np.max(np.abs(fast.outputs[:, u] - exact.outputs[:, u])) <= 1e-9 * fmax
    assert not np.array_equal(fast.y, exact.y)  # the register kernel ran


@pytest.mark.slow  # a register variant of its own (about 15 s cold)
def test_ogy_in_registers_captures_the_same_orbit():
    """OGY (forces held over each period, set between periods: each period a register-kernel call) on the
    chaotic 4.2 Hz car (the default 100 periods uncontrolled, 200 controlled): both kernels capture the
    period-1 UPO after the same waiting time, with held forces of hundreds of newtons on the way, and end on the
    same orbit to 1e-8 relative (the chaotic stretch before the capture grows the kernels' rounding difference
    by its exponent; measured 2e-15)."""
    from ridechaos.control.closedloop import simulate_controlled

    base = Config().replace({"road.frequency": 4.2})
    exact, fast = [simulate_controlled(base.replace({"solver.trajectory": k}), "ogy") for k in ("exact", "fast")]
    assert exact.success and fast.success
    for k in ("ogy_waiting_periods", "strobe_converged"):
        assert exact.metrics[k] == fast.metrics[k], k
    assert exact.metrics["strobe_converged"] and exact.metrics["ogy_waiting_periods"] is not None
    u = [CL.index("u_f"), CL.index("u_r")]
    assert np.max(np.abs(exact.outputs[:, u])) > 100.0  # the held forces acted
    scale = np.max(np.abs(exact.y[:, :8]), axis=0)
    assert _rel(fast.y[-400:, :8], exact.y[-400:, :8], scale) <= 1e-8
    assert not np.array_equal(fast.y, exact.y)  # the register kernel ran


def test_a_delay_off_the_step_grid_is_read_by_the_search_and_agrees_to_1e_12():
    """A delay of 400.3 steps (not a whole number: the ring's fixed-offset read does not apply, hist_eval reads
    it), body signals on a regular car (8 Hz, 0.02 m): the whole run within 1e-12 per state."""
    T = 1 / 8.0
    exact, fast = _controlled({"road.frequency": 8.0, "road.amplitude": 0.02, "control.tau": T * 400.3 / 400,
                               "control.on_periods": 3, "control.periods": 12})
    assert exact.success and fast.success
    scale = np.max(np.abs(exact.y[:, :8]), axis=0)
    assert _rel(fast.y[:, :8], exact.y[:, :8], scale) <= TOL
    assert not np.array_equal(fast.y, exact.y)  # the register kernel ran


def _history_after(n_steps: int, tau_periods: float = 1.0):
    """A Pyragas loop (4.2 Hz, switched on) run n_steps on the reference kernel: (loop, its history filled)."""
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.history import delay_observer, history_start

    cfg = Config().replace({"road.frequency": 4.2, "control.on_periods": 0,
                            "control.tau": tau_periods / 4.2})
    loop = closed_loop(cfg, "pyragas")
    y = np.zeros(loop.n)
    history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
    loop.cp[0] = 1.0
    st = integrate_fixed(loop.system, delay_observer(loop.H, Recorder(n_states=loop.n).state),
                         get_tableau("rk4"), y, 0.0, loop.h, n_steps)
    assert st.success
    return loop


def _probe(loop, s: np.ndarray):
    """y(s) by the register loop's delayed read and by hist_eval, at the times s [s] (tau added back)."""
    import numba

    from ridechaos.control.common import C_TAU
    from ridechaos.control.history import hist_eval
    from ridechaos.control.register_loop import _delayed

    prepare = registers_of(loop.system[0]).prepare

    @numba.njit(cache=False, _nrt=False)  # as the kernels (the prepared tuple holds arrays; no reference counts)
    def run(system, t, fast, ref):
        q = prepare(system)
        for i in range(t.shape[0]):
            d = _delayed(q, t[i])
            for m in range(8):
                fast[i, m] = d[m]
            hist_eval(system.H, t[i] - system.cp[C_TAU], ref[i], 0, 8)

    t = s + loop.cp[C_TAU]
    fast, ref = np.empty((t.size, 8)), np.empty((t.size, 8))
    run(loop.system, t, fast, ref)
    return fast, ref


def test_the_fixed_offset_read_equals_the_hermite_interpolant_at_the_grid_and_mid_steps():
    """tau = T = 400 steps: at the stored points and mid-steps the ring's direct read and its theta = 1/2 Hermite
    form equal hist_eval to rounding (1e-14 relative); before the first point both give the constant history;
    a time off the grid (theta = 0.3) is hist_eval's own value, bit for bit."""
    loop = _history_after(2000)
    h = loop.h
    j = np.arange(1000, 1990)
    grid, mid, off = j * h, (j + 0.5) * h, (j + 0.3) * h
    before = np.array([-0.5 * h, -7.0 * h, -400.5 * h])
    fast, ref = _probe(loop, np.concatenate([grid, mid, off, before]))
    scale = np.max(np.abs(ref), axis=0) + 1e-300
    n = j.size
    assert np.max(np.abs(fast[:2 * n] - ref[:2 * n]) / scale) <= 1e-14
    assert not np.array_equal(fast[n:2 * n], ref[n:2 * n])  # the mid-step form is its own expression
    np.testing.assert_array_equal(fast[2 * n:3 * n], ref[2 * n:3 * n])  # off the grid: hist_eval itself
    np.testing.assert_array_equal(fast[3 * n:], np.broadcast_to(loop.H.hconst[:8], (3, 8)))


def test_the_fixed_offset_read_falls_back_outside_the_kept_points():
    """Times past the last stored point, or older than the ring keeps, are hist_eval's values (its extrapolation,
    its clipping), not a stale ring entry."""
    loop = _history_after(3000)
    nbuf = loop.H.t.shape[0]
    h = loop.h
    s = np.array([3000.5 * h, 3001.0 * h, 3002.5 * h, (3000 - nbuf - 2) * h, (3000 - nbuf + 0.5 - 2) * h])
    fast, ref = _probe(loop, s)
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("overrides, controller", [({"control.actuator_bandwidth": 20.0}, "pyragas"),
                                                   pytest.param({}, "sliding-delayed", marks=pytest.mark.slow)],
                         ids=["actuator lag", "no register law"])  # slow: 19 s of its own loop's compile, cold
def test_a_loop_the_register_form_does_not_cover_runs_the_reference(overrides, controller):
    """An actuator lag (two more states) or a law without a register form: ``fast`` runs the reference kernel,
    bit for bit."""
    exact, fast = _controlled({"road.frequency": 4.2, "control.on_periods": 3, "control.periods": 3, **overrides},
                              controller)
    assert exact.success and np.array_equal(exact.y, fast.y) and np.array_equal(exact.outputs, fast.outputs)



@pytest.mark.slow  # a new process with empty caches (about 40 s of compile)
def test_the_exact_kernel_does_not_depend_on_what_was_compiled_before(tmp_path):
    """numba compiles a callee that leaves ``fastmath`` unset with the flags of its first caller and keeps that
    code for all (and in the disk cache): a helper first reached from the FMA-contracting register kernel once
    changed the exact kernel's last bits (found by tests/test_golden.py on a warm cache).  The package's njit makes
    the flag explicit; here a new process compiles the fast kernel first, then the exact one, and gets this
    process's exact numbers bit for bit."""
    import hashlib
    import os
    import subprocess
    import sys

    cfg = Config().replace({"road.kind": "iso8608", "solver.trajectory": "exact"})
    here = hashlib.sha256(ridechaos.simulate(cfg, duration=1.0).states.tobytes()).hexdigest()
    code = ("import hashlib, ridechaos as rc\n"
            "c = rc.default_config().replace({'road.kind': 'iso8608'})\n"
            "rc.simulate(c.replace({'solver.trajectory': 'fast'}), duration=0.2)\n"
            "r = rc.simulate(c.replace({'solver.trajectory': 'exact'}), duration=1.0)\n"
            "print(hashlib.sha256(r.states.tobytes()).hexdigest())\n")
    env = dict(os.environ, RIDECHAOS_CACHE_DIR=str(tmp_path / "rc"), NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == here


# --- the Lyapunov exponents in registers (analysis/lyapunov.py's register forms) ----------------------------

def _tangent_probe(cfg_overrides: dict, states: np.ndarray, t: np.ndarray):
    """(f, J v) of the half car by its tangent register form and by the scalar ``tangent``, at states (m, 16)."""
    import numba

    from ridechaos.analysis.lyapunov import tangent_system
    from ridechaos.integrate.plugins import rhs_of

    model = HalfCar.from_config(Config().replace(cfg_overrides))
    system = tangent_system(model.system, 8)
    spec = registers_of(system[0])
    prepare, forcing, rhs = spec.prepare, spec.forcing, spec.rhs
    variant = int(spec.variant(system))

    @numba.njit(cache=False, _nrt=False)
    def run(system, t, y, fast, ref):
        q = prepare(system)
        for i in range(t.shape[0]):
            yt = (y[i, 0], y[i, 1], y[i, 2], y[i, 3], y[i, 4], y[i, 5], y[i, 6], y[i, 7],
                  y[i, 8], y[i, 9], y[i, 10], y[i, 11], y[i, 12], y[i, 13], y[i, 14], y[i, 15])
            d = rhs(q, yt, forcing(q, t[i]), variant)
            for m in range(16):
                fast[i, m] = d[m]
            rhs_of(system, t[i], y[i], ref[i])

    fast, ref = np.empty_like(states), np.empty_like(states)
    run(system, t, states, fast, ref)
    return fast, ref


@pytest.mark.parametrize("overrides", [{}, {"stops.enabled": True}], ids=["no stops", "stops (variant 1)"])
def test_the_tangent_register_form_equals_the_scalar_tangent(overrides):
    """f and J v of the register form against the scalar ``tangent`` at 2000 random states (deflections up to
    +-0.2 m: on the stops where enabled; wheels up to 0.1 m off the road: contact off), to 1e-12 of each row's
    scale."""
    rng = np.random.default_rng(5)
    m = 2000
    x = np.column_stack([rng.uniform(-0.2, 0.2, m), rng.uniform(-0.3, 0.3, m), rng.uniform(-0.1, 0.1, (m, 2)),
                         rng.uniform(-2, 2, (m, 2)), rng.uniform(-3, 3, (m, 2))])
    v = rng.normal(size=(m, 8))
    fast, ref = _tangent_probe({"road.frequency": 4.2, **overrides}, np.hstack([x, v]), rng.uniform(0, 10, m))
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(scale[:8] > 0) and np.all(scale[8:] > 0)
    assert np.max(np.abs(fast - ref) / scale) <= TOL


def _lle_pair(overrides: dict, **kw):
    from ridechaos.analysis.lyapunov import lyapunov

    base = Config().replace(overrides)
    return [lyapunov(base.replace({"solver.trajectory": k}), **kw) for k in ("exact", "fast")]


@pytest.mark.parametrize("method, rel", [("variational", 1e-8), ("two-trajectory", 1e-4)])
def test_a_regular_orbit_has_the_reference_exponent(method, rel):
    """1.5 Hz (period 1, below the jump) on the stops: the largest exponent of the two kernels agrees.

    Variational: to 1e-8 relative (the trajectories agree to 1e-12; the log of the tangent's growth carries
    it).  Two trajectories: to 1e-4 (measured 8e-6), the method's own floor: each step rounds the two states
    (about 1e-17 m at 0.1 m) independently against their 1e-8 separation, 1e-9 of log d per step, up to 4e-7
    over a period's 400 steps against lambda T = -0.012."""
    exact, fast = _lle_pair({"road.frequency": 1.5, "stops.enabled": True}, transient_periods=50, periods=300,
                            method=method)
    assert exact.success and fast.success and exact.exponents[0] < 0
    assert fast.exponents[0] == pytest.approx(exact.exponents[0], rel=rel)
    assert np.max(np.abs(fast.running - exact.running)) <= rel * np.max(np.abs(exact.running))
    assert not np.array_equal(fast.running, exact.running)  # the register kernel ran


def test_a_chaotic_orbit_has_exponents_inside_each_others_bands():
    """4.2 Hz (chaotic, positive exponent): the two kernels' trajectories part, as chaos parts any two roundings;
    their estimates are positive and each lies in the other's 95 % band (the issue's contract for chaos)."""
    exact, fast = _lle_pair({"road.frequency": 4.2}, transient_periods=100, periods=600)
    lo_e, hi_e = exact.band[0]
    lo_f, hi_f = fast.band[0]
    assert exact.exponents[0] > 0 and fast.exponents[0] > 0 and lo_e > 0 and lo_f > 0
    assert lo_f <= exact.exponents[0] <= hi_f and lo_e <= fast.exponents[0] <= hi_e


def test_the_spectrum_runs_the_reference_kernel():
    """Eight tangent vectors (72 states) have no register form: without a transient (whose plain car would run
    in registers) ``fast`` is the reference, bit for bit."""
    exact, fast = _lle_pair({"road.frequency": 4.2}, spectrum=True, transient_periods=0, periods=20)
    assert exact.success and exact.exponents.size == 8
    assert np.array_equal(exact.exponents, fast.exponents) and np.array_equal(exact.running, fast.running)


def test_outputs_handed_over_never_outlive_their_step():
    """The register kernel hands the recorder the outputs of each step in its window; a run that stops there
    (here the divergence bound, met in the window) leaves none handed over for a later step or kernel."""
    from ridechaos.integrate.observers import I_GIVEN

    model = HalfCar.from_config(Config().replace({"road.frequency": 4.2}))
    T = model.road.period
    h = T / 400
    rec = Recorder(n_states=8, n_monitor=len(model.output_names), window=(0.0, 50 * T), bound=2.0)  # at step 32
    st = integrate_registers(model.system, rec.state, get_tableau("rk4"), np.zeros(8), 0.0, h, 400 * 50)
    assert not st.success and st.steps < 400 * 50 and rec.window_stats()["time"] > 0
    assert rec.ip[I_GIVEN] == 0

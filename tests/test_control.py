"""Chaos control: the compiled controllers, their metrics, and the test oracles (scikit-fuzzy, jitcdde)."""

import json
import math

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.cli import main
from ridechaos.control import fuzzy
from ridechaos.control.closedloop import simulate_controlled
from ridechaos.control.sliding_delayed import fuzzy_system, fuzzy_tables
from ridechaos.metrics import chattering_index, iso2631_wk, settling_time, wk_weighted_rms


def infer_py(x1: float, x2: float, F: np.ndarray) -> float:
    """:func:`ridechaos.control.fuzzy.infer` from Python."""
    return float(fuzzy.infer(float(x1), float(x2), np.ascontiguousarray(F, dtype=np.float64), 0, np.empty(10)))

CHAOTIC = {"road.frequency": 4.2}  # the default chaotic case (issue 3: lambda_1 ~ +0.15 1/s)


def test_fuzzy_inference_matches_scikit_fuzzy():
    """The compiled Mamdani inference equals scikit-fuzzy's control module (same membership functions, rules,
    sampled output universe) on a 13 x 11 grid of inputs, to 1e-9."""
    pytest.importorskip("skfuzzy")
    F = fuzzy_system(rc.default_config())
    sim = fuzzy.to_scikit_fuzzy(*fuzzy_tables(rc.default_config()))
    for x1 in np.linspace(0, 1, 13):
        for x2 in np.linspace(0, 1, 11):
            sim.input["s"], sim.input["sd"] = x1, x2
            sim.compute()
            assert infer_py(x1, x2, F) == pytest.approx(sim.output["k"], abs=1e-9)


def _tri_py(x, a, b, c):
    if x < a or x > c:
        return 0.0
    if x == b:
        return 1.0
    return (x - a) / (b - a) if x < b else (c - x) / (c - b)


def infer_merged(x1, x2, im, om, rules, n):
    """Reference Mamdani inference in Python: the aggregated set sampled at the n universe points merged with
    the clipped terms' corners, integrated as a piecewise-linear function (scikit-fuzzy's construction,
    written out as a single merge; the compiled form sums the grid and corrects the intervals with corners)."""
    x1, x2 = min(max(x1, 0.0), 1.0), min(max(x2, 0.0), 1.0)
    m1 = [_tri_py(x1, *im[i]) for i in range(3)]
    m2 = [_tri_py(x2, *im[i]) for i in range(3)]
    w = [0.0] * 5
    for i in range(3):
        for j in range(3):
            r = int(rules[i][j])
            w[r] = max(w[r], min(m1[i], m2[j]))
    du = 1.0 / (n - 1)
    pts = {k * du for k in range(n)}
    for q in range(5):
        a, b, c = om[q]
        if 0.0 < w[q] < 1.0:
            if b > a:
                pts.add(a + w[q] * (b - a))
            if c > b:
                pts.add(c - w[q] * (c - b))
    u = np.array(sorted(pts))
    y = np.array([max(min(w[q], _tri_py(v, *om[q])) for q in range(5)) for v in u])
    d = np.diff(u)
    area = np.sum(0.5 * d * (y[:-1] + y[1:]))
    moment = np.sum(d / 6.0 * (u[:-1] * (2 * y[:-1] + y[1:]) + u[1:] * (y[:-1] + 2 * y[1:])))
    return 0.0 if area <= 0 else moment / area


def _random_triangles(rng, count):
    """``count`` triangles on [0, 1], off the universe's grid, some of them shoulders (a == b or b == c)."""
    t = np.sort(rng.uniform(0, 1, (count, 3)), axis=1)
    t[0, :2] = 0.0  # a left shoulder at 0
    t[-1, 1:] = 1.0  # a right shoulder at 1
    if count > 3:
        t[2, 1] = t[2, 2]  # an inner right-angled triangle
    return t


@pytest.mark.parametrize("n", [2, 3, 7, 50, 101, 1001])
def test_fuzzy_inference_equals_the_merged_sample_construction(n):
    """The compiled inference (grid sums from the membership table, the chords holding corners replaced) equals
    the direct merge of samples and corners (:func:`infer_merged`) to 1e-12, on the default tables and on
    random off-grid ones with shoulders, for universes whose last sample k du rounds below 1 (n = 50) and
    coarse ones (n = 2, 3: every corner between two samples)."""
    rng = np.random.default_rng(n)
    c = rc.default_config().control
    tables = [(fuzzy.parse_mf(c.fuzzy_input_mf, 3, "in"), fuzzy.parse_mf(c.fuzzy_output_mf, 5, "out"),
               fuzzy.parse_rules(c.fuzzy_rules))]
    for _ in range(4):
        tables.append((_random_triangles(rng, 3), _random_triangles(rng, 5), rng.integers(0, 5, (3, 3))))
    for im, om, rules in tables:
        F = fuzzy.pack(im, im, om, np.asarray(rules, float), n)
        assert F.size == fuzzy.packed_size(n)
        xs = np.concatenate([rng.uniform(-0.2, 1.2, (60, 2)), [[0, 0], [1, 1], [0.5, 0.5], [0, 1]]])
        for x1, x2 in xs:
            assert infer_py(x1, x2, F) == pytest.approx(infer_merged(x1, x2, im, om, rules, n), abs=1e-12)


def test_fuzzy_inference_of_nan_is_nan():
    """A non-finite sliding surface (a failing run) gives a NaN gain, which the kernel then reports, rather
    than a number."""
    F = fuzzy_system(rc.default_config())
    assert math.isnan(infer_py(math.nan, 0.3, F)) and math.isnan(infer_py(0.3, math.nan, F))
    assert infer_py(math.inf, -math.inf, F) == pytest.approx(infer_py(1.0, 0.0, F), abs=0)


def test_fuzzy_inference_matches_scikit_fuzzy_off_the_grid():
    """scikit-fuzzy on random triangles (n = 37), where the clipped terms' corners and the terms' crossings fall
    between samples: the same output to 1e-9.  Their feet and peaks lie on samples: scikit-fuzzy's terms are
    the sampled arrays (linear between samples), which for a peak between two samples is another triangle
    than the one the configuration names (2.7e-3 apart in the centroid on one such table), while ridechaos
    evaluates the named triangles (the corners with them)."""
    pytest.importorskip("skfuzzy")
    rng = np.random.default_rng(7)
    im, om = (np.round(_random_triangles(rng, m) * 36) / 36 for m in (3, 5))
    R = fuzzy.parse_rules("VS M L; S L VL; M S VS")
    F = fuzzy.pack(im, im, om, R, 37)
    sim = fuzzy.to_scikit_fuzzy(im, im, om, R, 37)
    for x1, x2 in rng.uniform(0, 1, (60, 2)):
        sim.input["s"], sim.input["sd"] = x1, x2
        sim.compute()
        assert infer_py(x1, x2, F) == pytest.approx(sim.output["k"], abs=1e-9)


def test_fuzzy_gain_is_small_near_the_surface_and_large_far():
    F = fuzzy_system(rc.default_config())
    assert infer_py(0, 0, F) == pytest.approx(0.25 / 3, abs=1e-12)  # centroid of the VS triangle
    assert infer_py(1, 1, F) == pytest.approx(1 - 0.25 / 3, abs=1e-12)
    assert infer_py(0, 0, F) < infer_py(0.5, 0.5, F) < infer_py(1, 1, F)


def test_bad_fuzzy_tables_are_one_line_errors():
    with pytest.raises(rc.ConfigError, match="control.fuzzy_rules"):
        fuzzy.parse_rules("VS S; M")
    with pytest.raises(rc.ConfigError, match="control.fuzzy_input_mf"):
        fuzzy.parse_mf("0 0.5 0.2; 0 0.5 1; 0.5 1 1", 3, "control.fuzzy_input_mf")


def test_iso2631_wk_magnitudes():
    """|Wk| at 1, 4, 8, 16 Hz: 0.482, 0.967, 1.036, 0.769 (ISO 2631-1:1997 Table 3, to the 3 decimals given)."""
    w = np.abs(iso2631_wk(np.array([1.0, 4.0, 8.0, 16.0])))
    assert w == pytest.approx([0.482, 0.967, 1.036, 0.769], abs=6e-4)


def test_weighted_rms_of_a_sine_and_chattering_index():
    """A sine of amplitude a at f: weighted RMS = |Wk(f)| a / sqrt2; its power counts in the chattering index
    only above the cutoff (Parseval, exact for whole periods)."""
    dt = 1e-3
    t = np.arange(20000) * dt
    a = 2.0 * np.sin(2 * math.pi * 4.0 * t)
    assert wk_weighted_rms(a, dt) == pytest.approx(abs(iso2631_wk(4.0)) * 2 / math.sqrt(2), rel=1e-9)
    u = 100 * np.sin(2 * math.pi * 5.0 * t) + 10 * np.sin(2 * math.pi * 200.0 * t)
    assert chattering_index(u, dt, 30.0) == pytest.approx(50.0, rel=1e-9)  # 10^2 / 2


def test_strobe_verdicts_of_many_runs_are_those_of_each_run():
    """strobe_converged_many (the controlled ensembles' verdicts) gives strobe_converged's verdict run by run:
    converging, oscillating, a NaN increment inside and outside the last quarter, one increment at the
    tolerance, and too few samples."""
    from ridechaos.metrics import strobe_converged, strobe_converged_many

    rng = np.random.default_rng(3)
    m, tol = 41, 1e-3
    k = np.arange(m)[:, None]
    runs = [np.exp(-0.3 * k) * rng.normal(size=8), 0.01 * (-1.0) ** k * np.ones(8), rng.normal(size=(m, 8))]
    late, early = np.exp(-0.3 * k) * np.ones(8), np.exp(-0.3 * k) * np.ones(8)
    late[-3, 2], early[2, 5] = np.nan, np.nan
    edge = np.zeros((m, 8))
    edge[-5:, 0] = [0, tol, 0, tol, 0]
    S = np.stack(runs + [late, early, edge])
    want = [strobe_converged(s, tol)[0] for s in S]
    assert strobe_converged_many(S, tol).tolist() == want
    assert want == [True, False, False, False, True, True]
    assert strobe_converged_many(S[:, :7], tol).tolist() == [strobe_converged(s, tol)[0] for s in S[:, :7]]


def test_settling_time_definition():
    t = np.linspace(0, 10, 1001)
    err = np.exp(-t)
    assert settling_time(t, err, math.exp(-3), 0.0) == pytest.approx(3.0, abs=0.011)
    assert math.isnan(settling_time(t, 1 + 0 * t, 0.5, 0.0))


@pytest.fixture(scope="module")
def runs():
    """The four controllers at 4.2 Hz (compiling four closed-loop kernels: these tests are marked slow)."""
    cfg = rc.default_config().replace(CHAOTIC | {"control.on_periods": 60, "control.periods": 160})
    return {n: simulate_controlled(cfg, n) for n in ("passive", "pyragas", "sliding-delayed",
                                                      "fuzzy-sliding-delayed")}


@pytest.mark.slow
def test_passive_stays_chaotic(runs):
    m = runs["passive"].metrics
    assert runs["passive"].success and not m["chaos_removed"] and m["force_peak_n"]["front"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pyragas", "sliding-delayed", "fuzzy-sliding-delayed"])
def test_controllers_remove_the_chaos(runs, name):
    """At 4.2 Hz (chaotic without control) every controller drives the stroboscopic samples to one point
    (increments below settle_tolerance = 1 mm over the last quarter) and settles within 20 s."""
    r = runs[name]
    m = r.metrics
    assert r.success and m["chaos_removed"] and m["strobe_converged"]
    assert m["settling_time_s"] < 20.0
    assert m["strobe_increment_last_m"] < 1e-6


@pytest.mark.slow
def test_pyragas_is_non_invasive(runs):
    """On the stabilised orbit the Pyragas force vanishes: x(t) = x(t - T), so u -> 0 (below 1 N over the last
    period, against a peak of kN at the switch-on)."""
    r = runs["pyragas"]
    lag = round(r.T / (r.t[1] - r.t[0]))
    assert np.max(np.abs(r.outputs[-lag:, 2:4])) < 1.0
    assert r.metrics["force_peak_n"]["front"] > 100.0


@pytest.mark.slow
def test_fuzzy_tuning_reduces_chattering(runs):
    """The fuzzy-tuned switching gain chatters less than the fixed gain at the same K_max = K = 2: chattering
    index (force power above 30 Hz) smaller by at least 5x front and rear (measured ~6x front, ~10x rear)."""
    a = runs["sliding-delayed"].metrics["chattering_index_n2"]
    b = runs["fuzzy-sliding-delayed"].metrics["chattering_index_n2"]
    for side in ("front", "rear"):
        assert b[side] * 5 <= a[side]


@pytest.mark.slow
def test_chattering_at_equal_settling():
    """Issue 5's comparison at equal settling (within 20 %): sign K = 2 (settles 7.94 s) against the fuzzy
    tuning with K_max = 0.6 (6.94 s), defaults otherwise (100 periods off, 200 on).  Measured (2026-12-14):
    chattering 604 / 40.2 N^2 against 27.0 / 3.97 N^2: 22x front, 10.1x rear.  The rear ratio is bounded by a
    floor (~4 N^2) of the smooth part of the law (K -> 0 gives the same, docs/paper-notes.md), so it is asserted
    with a margin for platform round-off in the chaotic transient: >= 10x front, >= 8x rear."""
    cfg = rc.default_config().replace(CHAOTIC)
    sign = simulate_controlled(cfg, "sliding-delayed").metrics
    fz = simulate_controlled(cfg.replace({"control.switching_gain_heave": 0.6,
                                          "control.switching_gain_pitch": 0.6}), "fuzzy-sliding-delayed").metrics
    assert abs(fz["settling_time_s"] / sign["settling_time_s"] - 1) <= 0.2
    a, b = sign["chattering_index_n2"], fz["chattering_index_n2"]
    assert b["front"] * 10 <= a["front"] and b["rear"] * 8 <= a["rear"]


@pytest.mark.slow
def test_controlled_run_records_everything(runs, tmp_path):
    r = runs["fuzzy-sliding-delayed"]
    ds = r.to_dataset()
    for name in ("u_f", "u_r", "sliding_surface_heave", "switching_gain_heave", "x_b", "error_integral_heave"):
        assert name in ds and np.all(np.isfinite(ds[name].values))
    assert json.loads(ds.attrs["metrics_json"])["controller"] == "fuzzy-sliding-delayed"


@pytest.mark.slow
def test_gain_bound_eq13_is_reported(runs):
    """Eq. (13) along the fixed-gain run: a positive bound per channel; the default K = 2 m/s^2 meets it only
    part of the time (the bound is sufficient, not necessary: the chaos is removed anyway)."""
    g = runs["sliding-delayed"].metrics["gain_bound_eq13"]
    for ch in ("heave", "pitch"):
        assert 0 < g[ch]["bound_p95"] <= g[ch]["bound_max"] and 0 <= g[ch]["satisfied_fraction"] <= 1
        assert g[ch]["gain_max"] == pytest.approx(2.0)


def test_cli_control_json_and_bad_input(tmp_path, capsys):
    rc_ = main(["control", "--controller", "pyragas", "--set", "control.on_periods=20", "--set", "control.periods=60",
                "--out", str(tmp_path / "c.nc"), "--json", "-q"])
    assert rc_ == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("settling_time_s", "power_paper_eq14_w", "largest_lyapunov_exponent", "chaos_removed"):
        assert key in out
    assert out["largest_lyapunov_exponent"] < 0 and out["chaos_removed"] is True
    assert set(out["power_paper_eq14_w"]) == {"front", "rear"}
    # eq. (14) read with the suspension velocity: (1/T) int |U dSWS/dt| dt, the energy over the controlled time
    span = 60 / 4.2  # control.periods forcing periods at the default chaotic case's 4.2 Hz [s]
    for side in ("front", "rear"):
        assert out["power_eq14_velocity_w"][side] == pytest.approx(out["energy_j"][side] / span, rel=1e-3)
    assert (tmp_path / "c.nc").exists()
    assert main(["control", "--controller", "ogy-typo"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--controller" in err[0]
    assert main(["control", "--set", "control.tau=-1"]) == 2
    capsys.readouterr()
    # a delay whose history could not be kept (found by tests/test_fuzz.py on robustness): one line, exit 2
    for cmd in (["control", "--no-lle"], ["robustness", "--samples", "1", "--no-lle", "--no-fullcar"]):
        assert main(["-q", *cmd, "--set", "control.tau=1e40"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "delay history" in err[0] and "control.tau" in err[0]


@pytest.mark.slow
def test_closed_loop_lyapunov_exponent_sign():
    """Two-trajectory estimate with history renormalisation: positive without control, negative with Pyragas."""
    from ridechaos.control.closedloop import closed_loop_lle

    cfg = rc.default_config().replace(CHAOTIC | {"control.on_periods": 60, "control.periods": 200})
    assert closed_loop_lle(cfg, "passive") > 0.05
    assert closed_loop_lle(cfg, "pyragas") < -0.1


def _jitcdde_car(cfg, tau, K):
    """The car with Pyragas body feedback as a jitcdde model (bilateral tires: smooth right-hand side)."""
    import symengine as se
    from jitcdde import jitcdde, t, y

    from ridechaos.models import halfcar as hc

    model = hc.HalfCar.from_config(cfg)
    p = model.p
    A, f, al = cfg.road.amplitude, cfg.road.frequency, cfg.road.phase
    w = 2 * math.pi * f
    zf, zr = A * se.sin(w * t), A * se.sin(w * t + al)
    dzf, dzr = A * w * se.cos(w * t), A * w * se.cos(w * t + al)
    xb, th, xw_f, xw_r, vb, om, vf, vr = (y(i) for i in range(8))
    sth, cth = se.sin(th), se.cos(th)
    lf, lr = p[hc.P_LF], p[hc.P_LR]
    Xf = p[hc.P_XSF] + xb - xw_f - lf * sth
    Xr = p[hc.P_XSR] + xb - xw_r + lr * sth
    Vf = vb - vf - lf * cth * om
    Vr = vb - vr + lr * cth * om
    Ff = (p[hc.P_KF2] + p[hc.P_KF2C] * Xf**2) * Xf + (p[hc.P_CF2] + p[hc.P_CF2C] * Vf**2) * Vf
    Fr = (p[hc.P_KR2] + p[hc.P_KR2C] * Xr**2) * Xr + (p[hc.P_CR2] + p[hc.P_CR2C] * Vr**2) * Vr
    zetf = p[hc.P_ZSF] + xw_f - zf
    zetr = p[hc.P_ZSR] + xw_r - zr
    Nf = -((p[hc.P_KF1] + p[hc.P_KF1C] * zetf**2) * zetf + p[hc.P_CF1] * (vf - dzf))
    Nr = -((p[hc.P_KR1] + p[hc.P_KR1C] * zetr**2) * zetr + p[hc.P_CR1] * (vr - dzr))
    sig = [y(0), y(1), y(4), y(5)]
    sig_d = [y(0, t - tau), y(1, t - tau), y(4, t - tau), y(5, t - tau)]
    uf = sum(K[0, i] * (sig_d[i] - sig[i]) for i in range(4))
    ur = sum(K[1, i] * (sig_d[i] - sig[i]) for i in range(4))
    af, ar = Ff - uf, Fr - ur
    g = p[hc.P_G]
    rhs = [vb, om, vf, vr, -(af + ar) / p[hc.P_MB] - g, (af * lf - ar * lr) * cth / p[hc.P_J],
           (af + Nf) / p[hc.P_MF] - g, (ar + Nr) / p[hc.P_MR] - g]
    return jitcdde(rhs, max_delay=tau, verbose=False)


def test_controlled_car_against_jitcdde():
    """The Pyragas-controlled car (bilateral tires, control on from t = 0, history = rest) against jitcdde
    (adaptive Bogacki-Shampine with Hermite history, rtol 1e-9): states agree to 1e-6 over 10 periods."""
    pytest.importorskip("jitcdde")
    from ridechaos.control.pyragas import gain_matrix

    cfg = rc.default_config().replace({"nonlinear.tire_contact": "bilateral", "road.frequency": 2.5,
                                       "road.amplitude": 0.02, "control.kind": "pyragas",
                                       "control.on_periods": 0, "control.periods": 10, "control.output_stride": 1})
    run = simulate_controlled(cfg, "pyragas", metrics=False)
    T = 1 / 2.5
    dde = _jitcdde_car(cfg, T, gain_matrix(cfg))
    dde.constant_past(np.zeros(8), time=0.0)
    dde.set_integration_parameters(rtol=1e-9, atol=1e-11, first_step=1e-5, max_step=1e-3, min_step=1e-14)
    dde.compile_C(simplify=False, do_cse=False, verbose=False)
    dde.step_on_discontinuities()
    worst = 0.0
    for k in range(1, 11):
        ref = dde.integrate(k * T)
        i = np.argmin(np.abs(run.t - k * T))
        worst = max(worst, float(np.max(np.abs(run.y[i, :8] - ref))))
    print("jitcdde max difference", worst)
    assert worst < 1e-6, worst


def test_constant_history_before_the_switch_on():
    """control.history = constant: at the switch-on the delayed state is the given constant, so the Pyragas
    force is K [c - s(t_on)] (here c = rest, s the body signals x_b, theta, v_b, omega)."""
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.pyragas import gain_matrix

    cfg = rc.default_config().replace(CHAOTIC | {"control.on_periods": 5, "control.periods": 1,
                                                 "control.output_stride": 1, "control.history": "constant",
                                                 "control.history_state": "0 0 0 0 0 0 0 0"})
    run = simulate_controlled(cfg, "pyragas", metrics=False)
    i = int(np.argmin(np.abs(run.t - run.t_on))) + 1  # the first sample after the switch-on
    y = run.y[i]
    K = gain_matrix(cfg)
    u = K @ (-np.array([y[0], y[1], y[4], y[5]]))
    assert run.output("u_f")[i] == pytest.approx(u[0], rel=1e-12, abs=1e-9)
    assert run.output("u_r")[i] == pytest.approx(u[1], rel=1e-12, abs=1e-9)
    loop = closed_loop(cfg, "pyragas")
    loop.switch_on(1.0, np.arange(float(loop.n)))
    assert np.array_equal(loop.delayed(0.5)[:8], np.zeros(8))
    with pytest.raises(rc.ConfigError, match="control.history_state"):
        closed_loop(cfg.replace({"control.history_state": "1 2 3"}), "pyragas")


def test_actuator_saturation_and_lag_on_constructed_signals():
    """common.actuate: the command is clipped at +-F_max, and the lag tau_a u' = sat(u_c) - u obeys the exact
    response of a first-order lag to a sine, amplitude 1 / sqrt(1 + (w tau_a)^2), phase -atan(w tau_a)."""
    from ridechaos._jit import njit
    from ridechaos.control.common import C_FMAX, C_LAG, W_SIZE, W_U, W_UC, actuate

    @njit
    def act(y, cp, w, dact):
        actuate(y, cp, w, dact)

    cp = np.zeros(8)
    cp[C_FMAX] = 100.0
    w = np.zeros(W_SIZE)
    w[W_U:W_U + 2] = [250.0, -30.0]
    y = np.zeros(10)
    d = np.zeros(2)
    act(y, cp, w, d)
    assert list(w[W_U:W_U + 2]) == [100.0, -30.0] and list(w[W_UC:W_UC + 2]) == [250.0, -30.0]
    assert list(d) == [0.0, 0.0]
    # lag: RK4 on the actuator state driven by a sine command of 10 N at 3 Hz, tau_a = 0.02 s
    cp[C_FMAX] = 0.0
    tau_a, f, A = 0.02, 3.0, 10.0
    cp[C_LAG] = tau_a
    om = 2 * np.pi * f

    def deriv(t, ua):
        w[W_U], w[W_U + 1] = A * np.sin(om * t), 0.0
        y[8] = ua
        act(y, cp, w, d)
        assert w[W_U] == ua
        return d[0]

    h, t, ua = 1e-3, 0.0, 0.0
    for _ in range(2000):  # 2 s: transients (e^{-100}) gone
        k1 = deriv(t, ua)
        k2 = deriv(t + h / 2, ua + h / 2 * k1)
        k3 = deriv(t + h / 2, ua + h / 2 * k2)
        k4 = deriv(t + h, ua + h * k3)
        ua += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    exact = A / np.sqrt(1 + (om * tau_a) ** 2) * np.sin(om * t - np.arctan(om * tau_a))
    assert ua == pytest.approx(exact, abs=1e-6)  # RK4 at h / tau_a = 0.05: error ~5e-8 N


def test_lqr_against_a_hand_solved_riccati_case():
    """Double integrator x'' = u, Q = I, R = 1: the Riccati solution by hand is X = [[sqrt3, 1], [1, sqrt3]],
    so K = [1, sqrt3] and the closed-loop poles are -(sqrt3 +- j) / 2."""
    from ridechaos.control.lqr import lqr_gain

    K, E = lqr_gain(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))
    assert K.ravel() == pytest.approx([1.0, math.sqrt(3.0)], rel=1e-12)
    assert sorted(E, key=lambda z: z.imag) == pytest.approx([-(math.sqrt(3) + 1j) / 2, -(math.sqrt(3) - 1j) / 2],
                                                             rel=1e-12)


def test_lqr_design_on_the_half_car():
    """B of the linearised car is the actuator map (1/m_b, -l_f/J, -1/m_f | 1/m_b, l_r/J, -1/m_r); the gain
    solves the Riccati equation (scipy's solve_continuous_are as the oracle) and the loop A - BK is stable."""
    from scipy.linalg import solve_continuous_are

    from ridechaos.control.lqr import gain_matrix, linearise

    cfg = rc.default_config()
    v = cfg.vehicle
    A, B = linearise(cfg)
    ref = np.zeros((8, 2))
    ref[4], ref[5, 0], ref[5, 1], ref[6, 0], ref[7, 1] = 1 / v.mb, -v.lf / v.J, v.lr / v.J, -1 / v.mf, -1 / v.mr
    assert B == pytest.approx(ref, rel=1e-12, abs=1e-15)
    K = gain_matrix(cfg)
    Q = np.diag([float(x) for x in cfg.control.lqr_q.split()])
    R = np.diag([float(x) for x in cfg.control.lqr_r.split()])
    X = solve_continuous_are(A, B, Q, R)
    assert K == pytest.approx(np.linalg.solve(R, B.T @ X), rel=1e-6)
    assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
    with pytest.raises(rc.ConfigError, match="control.lqr_q"):
        gain_matrix(cfg.replace({"control.lqr_q": "1 2"}))

"""Poincaré sections (root-found plane crossings), bifurcation diagrams, and the regime classifier."""

import numpy as np
import pytest

from ridechaos.analysis.bifurcation import bifurcation
from ridechaos.analysis.classify import classify, classify_samples
from ridechaos.analysis.poincare import poincare

CHAOTIC = {"nonlinear.kf2_cubic": 3e5, "nonlinear.kr2_cubic": 3e5, "nonlinear.tire_contact": "unilateral"}


def test_plane_crossings_agree_with_a_much_finer_integration(cfg):
    c = cfg.replace({**CHAOTIC, "road.frequency": 3.0, "solver.steps_per_period": 800})
    coarse = poincare(c, plane="v_b", level=0.0, direction=-1, transient_periods=5, periods=5)
    fine = poincare(c.replace({"solver.steps_per_period": 16 * 800}), plane="v_b", level=0.0, direction=-1,
                    transient_periods=5, periods=5)
    assert coarse.success and coarse.time.size == fine.time.size >= 5
    # RK4 + cubic Hermite dense output, h = T/800: crossings to ~1e-9 (1e-8 required)
    assert np.max(np.abs(coarse.points - fine.points)) < 1e-8
    assert np.max(np.abs(coarse.time - fine.time)) < 1e-8
    assert np.max(np.abs(coarse.points[:, 4])) < 1e-15  # on the plane v_b = 0
    # a nearest-sample section would be off by O(h |dv_b/dt|): the root finding matters
    h = 1 / (3.0 * 800)
    assert h * 5.0 > 1e-4


def test_crossing_directions(cfg):
    c = cfg.replace({"road.frequency": 3.0})
    up = poincare(c, plane="x_b", level=0.0, direction=1, transient_periods=50, periods=20)
    down = poincare(c, plane="x_b", level=0.0, direction=-1, transient_periods=50, periods=20)
    both = poincare(c, plane="x_b", level=0.0, direction=0, transient_periods=50, periods=20)
    assert np.all(up.points[:, 4] > 0) and np.all(down.points[:, 4] < 0)
    assert both.time.size == up.time.size + down.time.size
    assert up.time.size == pytest.approx(20, abs=1)  # period-1: one upward crossing per period


def test_stroboscopic_section_phase(cfg):
    s = poincare(cfg, phase=np.pi / 2, transient_periods=10, periods=10)
    T = 1 / cfg.road.frequency
    np.testing.assert_allclose(np.diff(s.time), T, atol=1e-12)
    assert (s.time[0] - 10 * T) == pytest.approx(T / 4, abs=1e-12)


def test_classifier_on_constructed_signals():
    rng = np.random.default_rng(0)
    n = np.arange(1000)
    period2 = np.column_stack([np.where(n % 2, 1.0, -0.5), np.where(n % 2, 0.3, 0.7)]) + 1e-9 * rng.normal(size=(1000, 2))
    assert classify_samples(period2).label == "periodic-2"
    quasi = np.column_stack([np.cos(n * 1.0) + np.cos(n * np.sqrt(2.0)), np.sin(n * 1.0)])
    q = classify_samples(quasi)
    assert q.label == "quasi-periodic" and q.k_01 < 0.2
    x = np.empty(1000)
    x[0] = 0.3
    for i in range(999):
        x[i + 1] = 4.0 * x[i] * (1 - x[i])  # logistic map at r = 4: chaotic (Lyapunov exponent ln 2)
    c = classify_samples(x)
    assert c.label == "chaotic" and c.k_01 > 0.8
    # with a Lyapunov band the exponent decides
    assert classify_samples(x, lyapunov_band=(0.6, 0.8)).label == "chaotic"
    assert classify_samples(quasi, lyapunov_band=(-0.01, 0.01)).label == "quasi-periodic"
    # a positive exponent that the 0-1 test contradicts (K <= 0.5) is not called chaotic
    d = classify_samples(quasi, lyapunov_band=(0.1, 0.2))
    assert d.label == "unresolved" and "disagree" in d.reasons[0]


def test_classify_transient_chaos_is_not_called_chaotic(cfg):
    """At the defaults, 4.525 Hz approaches a period-2 orbit through ~700 chaotic-looking periods (classify.py
    rule 4; the report's quasi-periodic check): over 200 + 500 periods the exponent's band is above 0
    ([0.004, 0.042] 1/s, measured) while the 0-1 test says regular (K = -0.15), so the label is unresolved."""
    c = classify(cfg.replace({"road.frequency": 4.525}), transient_periods=200, periods=500)
    assert c.lyapunov_band[0] > 0 and c.k_01 <= 0.5
    assert c.label == "unresolved" and "disagree" in c.reasons[0]


def test_classifier_sees_converging_samples():
    """Slow transients (classify.py, 'Slow transients'): geometric convergence to a period-n orbit is periodic-n
    with ``converging`` set; an alias of the decaying oscillation is not taken for the period; a settled or a
    levelling-off sequence is not taken for convergence."""
    j = np.arange(100)
    # a spiral into (1, 0) turning 2 pi / 5 per sample, shrinking 0.98 per sample: 5-step differences within
    # the tolerance from the start (0.005 (1 - 0.98^5) = 4.8e-4 < 2e-3), 1-step differences not (5.8e-3)
    spiral = np.column_stack([1 + 0.005 * 0.98**j * np.cos(0.4 * np.pi * j), 0.005 * 0.98**j * np.sin(0.4 * np.pi * j)])
    c = classify_samples(spiral, scale=np.array([1.0, 1.0]))
    assert c.label == "periodic-1" and c.period == 1 and c.converging
    assert "repeat after 5 periods" in c.reasons[0] and "decades per forcing period" in c.reasons[1]
    # not while the exponent says chaos
    assert classify_samples(spiral, scale=np.array([1.0, 1.0]), lyapunov_band=(0.1, 0.2)).label == "periodic-5"
    # a period-2 orbit approached geometrically: the 1-step differences level off at 0.6, the 2-step ones decay
    approach = np.column_stack([0.3 * (-1.0) ** j + 0.1 * 0.9**j, 0.2 + 0.05 * 0.9**j])
    c2 = classify_samples(approach, lyapunov_band=(-0.5, -0.3))
    assert c2.label == "periodic-2" and c2.converging
    # settled: the ordinary rule, nothing converging
    settled = np.column_stack([0.3 * (-1.0) ** j, 0.2 + 0 * j])
    c3 = classify_samples(settled, lyapunov_band=(-0.5, -0.3))
    assert c3.label == "periodic-2" and not c3.converging
    # too slow to tell within the window (0.999 per sample: 0.04 decades over it): stays unresolved
    creep = np.column_stack([1 + 0.05 * 0.999**j * np.cos(2.0 * j), 0.05 * 0.999**j * np.sin(2.0 * j)])
    assert classify_samples(creep, scale=np.array([1.0, 1.0]), lyapunov_band=(-0.5, -0.3)).label == "unresolved"


def test_the_zero_one_test_only_where_the_label_needs_it():
    """zero_one_if_needed (the maps'): the same label and period as the eager classifier on every kind of
    series (periodic, converging, quasi-periodic, chaotic, disputed), K NaN exactly where a period was found,
    and the eager K (bit for bit) where none was."""
    rng = np.random.default_rng(0)
    n = np.arange(1000)
    j = np.arange(100)
    x = np.empty(1000)
    x[0] = 0.3
    for i in range(999):
        x[i + 1] = 4.0 * x[i] * (1 - x[i])
    quasi = np.column_stack([np.cos(n * 1.0) + np.cos(n * np.sqrt(2.0)), np.sin(n * 1.0)])
    cases = [
        (np.column_stack([np.where(n % 2, 1.0, -0.5), np.where(n % 2, 0.3, 0.7)]) + 1e-9 * rng.normal(size=(1000, 2)),
         {}),
        (np.column_stack([1 + 0.005 * 0.98**j * np.cos(0.4 * np.pi * j), 0.005 * 0.98**j * np.sin(0.4 * np.pi * j)]),
         {"scale": np.array([1.0, 1.0])}),
        (np.column_stack([0.3 * (-1.0) ** j + 0.1 * 0.9**j, 0.2 + 0.05 * 0.9**j]), {"lyapunov_band": (-0.5, -0.3)}),
        (quasi, {}), (quasi, {"lyapunov_band": (0.1, 0.2)}), (quasi, {"lyapunov_band": (-0.01, 0.01)}),
        (x, {}), (x, {"lyapunov_band": (0.6, 0.8)}),
    ]
    labels = set()
    for s, kw in cases:
        eager = classify_samples(s, **kw)
        lazy = classify_samples(s, zero_one_if_needed=True, **kw)
        assert (lazy.label, lazy.period, lazy.converging) == (eager.label, eager.period, eager.converging)
        if eager.period > 0:
            assert np.isnan(lazy.k_01) and np.isfinite(eager.k_01)
        else:
            assert lazy.k_01 == eager.k_01 and lazy.reasons == eager.reasons
        labels.add(eager.label)
    assert {"periodic-2", "periodic-1", "quasi-periodic", "chaotic", "unresolved"} <= labels


def test_classify_half_car_slow_transient(cfg):
    """At 3.1 Hz (exponent about -0.2 1/s, so transients shrink by ~0.94 per period) 100 transient periods leave
    a decaying oscillation that repeats after 5 periods to the tolerance; the classifier sees the convergence
    to the period-1 orbit that 1100 transient periods show settled (checked: detect_period 1 there)."""
    c = cfg.replace({"road.frequency": 3.1, "solver.steps_per_period": 200})
    short = classify(c, transient_periods=100, periods=60)
    assert short.label == "periodic-1" and short.converging
    assert "repeat after 5 periods" in " ".join(short.reasons)
    long = classify(c, transient_periods=1100, periods=60)
    assert long.label == "periodic-1" and not long.converging


def test_classify_half_car(cfg):
    periodic = classify(cfg.replace({"road.frequency": 3.0, "nonlinear.kf2_cubic": 3e5}), transient_periods=150,
                        periods=300)
    assert periodic.label == "periodic-1" and periodic.lyapunov_band[1] < 0
    chaotic_but_invalid = classify(cfg.replace({**CHAOTIC, "road.frequency": 4.2}), transient_periods=200,
                                   periods=500)
    # chaotic evidence (positive exponent), but the suspension leaves its travel: never called chaotic
    assert chaotic_but_invalid.lyapunov_band[0] > 0
    assert chaotic_but_invalid.label == "non-physical"
    diverged = classify(cfg.replace({"solver.divergence_bound": 0.01}))
    assert diverged.label == "diverged"


def test_bifurcation_diagram(cfg):
    b = bifurcation(cfg.replace(CHAOTIC), values=np.linspace(4.3, 4.5, 5), transient_periods=150, record_periods=32)
    assert b.samples.shape == (5, 32) and not b.failed.any()
    assert np.all(b.period[b.period > 0] <= 8)
    for row, p in zip(b.samples, b.period):
        if p == 1:
            assert np.ptp(row) < 1e-3 * np.max(np.abs(row)) + 1e-9
    no_cont = bifurcation(cfg.replace(CHAOTIC), values=np.linspace(4.3, 4.5, 3), transient_periods=50,
                          record_periods=16, continuation=False)
    assert not no_cont.continuation and no_cont.samples.shape == (3, 16)

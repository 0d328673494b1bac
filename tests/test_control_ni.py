"""``fuzzy-sliding-ni``: the paper's fuzzy sliding-mode delayed feedback made non-invasive (issue 21).

Reference: at 4.2 Hz (chaotic, A = 0.08 m) the passive car has a period-1 UPO; a non-invasive controller
ends on it with a vanishing force, as Pyragas does (tests/test_floquet.py)."""

import math

import numpy as np
import pytest

import ridechaos as rc

CFG = rc.default_config().replace({"road.frequency": 4.2})


def _last_period(run):
    return round(run.T / (run.t[1] - run.t[0]))


@pytest.mark.slow  # 50 s cold (the loop's compile); .ci/run runs it among the first slow cases
def test_the_variant_ends_on_the_upo_and_the_papers_law_does_not():
    """Non-invasive: the variant's controlled orbit is a UPO of the passive car (Newton on the passive
    stroboscopic map from it moves it by < 1e-6) and its force over the last period is below 1 % of the
    peak (measured: 0 N against 12.8 kN). The paper's law, by contrast, holds a steady force of about
    1.26 kN (front) and its orbit lies 78 mm from the passive UPO (docs/paper-notes.md, Control III)."""
    from ridechaos.analysis.orbits import find_periodic_orbit
    from ridechaos.control.closedloop import simulate_controlled

    ni = simulate_controlled(CFG, "fuzzy-sliding-ni")
    N = _last_period(ni)
    assert ni.metrics["chaos_removed"]
    ctrl = ni.t >= ni.t_on
    peak = np.max(np.abs(ni.outputs[ctrl, 2:4]))
    assert peak > 1000.0  # N: a real transient
    assert np.max(np.abs(ni.outputs[-N:, 2:4])) < 0.01 * peak
    for ch in ("heave", "pitch"):  # S -> 0 (the paper's law: S settles at a constant)
        assert np.max(np.abs(ni.output(f"sliding_surface_{ch}")[-N:])) < 1e-6
    x = ni.strobe_y[-1, :8]
    upo = find_periodic_orbit(CFG, guess=x)
    assert upo.success and not upo.stable
    assert np.max(np.abs(upo.x0 - x)) < 1e-6

    paper = simulate_controlled(CFG, "fuzzy-sliding-delayed")
    u = paper.outputs[-N:, 2:4]
    assert np.max(np.abs(u)) > 500.0  # N, steady: the invasive bias
    assert np.max(np.std(u, axis=0)) < 1e-3 * np.max(np.abs(u))  # and constant
    xp = paper.strobe_y[-1, :8]
    near = find_periodic_orbit(CFG, guess=xp)
    assert not near.success or np.max(np.abs(near.x0 - xp)) > 0.01  # m: not the car's own orbit


def test_parameters_keep_the_papers_law_unchanged():
    """The paper's law keeps its offsets, its plain integral and sign(S) (fuzzy mode ignores the boundary
    layer); the variant has none of them."""
    from ridechaos.control import fuzzy_sliding_delayed, fuzzy_sliding_ni, sliding_delayed as sd
    from ridechaos.models.halfcar import HalfCar

    m = HalfCar.from_config(CFG)
    p = fuzzy_sliding_delayed.parameters(CFG.replace({"control.boundary_layer_heave": 0.5}), m)
    assert p[sd.CP_WASH] == 0.0 and np.all(p[sd.CP_PHI:sd.CP_PHI + 2] == 0.0)
    v = fuzzy_sliding_ni.parameters(CFG, m)
    assert v[sd.CP_WASH] == CFG.control.ni_washout > 0 and np.all(v[sd.CP_PHI:sd.CP_PHI + 2] > 0)
    cp = v.copy()
    sd.switch_on(cp, np.ones(8), np.zeros(8))
    assert np.all(cp[sd.CP_EON:sd.CP_EON + 4] == 0.0)  # no offsets recorded
    sd.switch_on(p, np.ones(8), np.zeros(8))
    assert np.all(p[sd.CP_EON:sd.CP_EON + 4] == 1.0)


def test_on_phase_moves_the_switch_on_within_the_period():
    from ridechaos.control.closedloop import simulate_controlled

    cfg = CFG.replace({"control.on_periods": 4, "control.periods": 2})
    a = simulate_controlled(cfg, "passive", metrics=False)
    b = simulate_controlled(cfg.replace({"control.on_phase": math.pi / 2}), "passive", metrics=False)
    assert b.t_on - a.t_on == pytest.approx(a.T / 4, abs=a.h / 2)
    with pytest.raises(rc.ConfigError, match="control.on_phase"):
        cfg.replace({"control.on_phase": 7.0})


@pytest.mark.slow
def test_variant_is_robust_over_a_seeded_monte_carlo():
    """+-10 % on every vehicle parameter, 40 seeded plants (robustness.seed), the +8 % mass plant: at least
    95 % succeed (measured 40 / 40 and the mass case; N = 200 in docs/paper-notes.md)."""
    from ridechaos.control.robustness import robustness

    res = robustness(CFG, "fuzzy-sliding-ni", samples=40, fullcar=False)
    assert res.mass["success"]
    assert res.summary()["success_rate"] >= 0.95


@pytest.mark.slow
def test_variant_multipliers_inside_the_unit_circle():
    from ridechaos.control.floquet import controlled_floquet

    fl = controlled_floquet(CFG, "fuzzy-sliding-ni", k=6)
    assert fl.stable and fl.max_abs < 1.0


def test_design_refuses_what_it_cannot_design(capsys, tmp_path):
    from ridechaos.cli import main

    assert main(["design", "--controller", "ogy"]) == 2
    assert main(["design", "--controller", "pyragas", "--out", str(tmp_path / "d.csv")]) == 2  # not a .toml
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--controller" in err[0] and "--out" in err[1]


@pytest.mark.slow
def test_design_of_the_variant_is_at_least_as_stable_as_its_defaults(tmp_path, capsys):
    """The design's controlled orbit contracts at least as fast as the default gains' (|mu| = 0.896 at the
    defaults, measured), and its TOML loads back as the same [control] values."""
    from ridechaos.cli import main
    from ridechaos.control.floquet import controlled_floquet

    out = tmp_path / "ni.toml"
    assert main(["--quiet", "design", "--controller", "fuzzy-sliding-ni", "--out", str(out), "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    cfg = rc.load_config(out)
    assert cfg.control.kind == "fuzzy-sliding-ni"
    for k, v in d["values"].items():
        assert cfg[k] == pytest.approx(v, rel=1e-15)
    default = controlled_floquet(CFG, "fuzzy-sliding-ni", k=4).max_abs
    assert d["max_abs_multiplier"] < 1.0 and d["max_abs_multiplier"] <= default + 1e-9


@pytest.mark.slow
def test_variant_succeeds_from_every_switch_on_phase():
    """24 switch-on phases within the forcing period (control.on_phase = 2 pi k / 24): all remove the chaos
    (measured 24 / 24; the same for Pyragas and the paper's law, docs/paper-notes.md)."""
    from ridechaos.control.closedloop import simulate_controlled

    ok = [simulate_controlled(CFG.replace({"control.on_phase": 2 * math.pi * k / 24}), "fuzzy-sliding-ni")
          .metrics["chaos_removed"] for k in range(24)]
    assert sum(ok) == 24


@pytest.mark.slow
def test_design_of_the_papers_law_says_its_bound_has_no_fixed_point():
    """Eq. (13) along the paper's fuzzy law's own run grows with K (measured K_h 2 -> 5.9 -> 23 -> 54 m/s^2)
    and the larger gains no longer remove the chaos: the design keeps the configured K = 2 and says why."""
    from ridechaos.control.design import design

    d = design(CFG, "fuzzy-sliding-delayed")
    assert "no fixed point" in d.criterion
    assert d.values["control.switching_gain_heave"] == CFG.control.switching_gain_heave
    bounds = [c["bound"]["control.switching_gain_heave"] for c in d.candidates if "bound" in c]
    assert len(bounds) >= 2 and all(b > a for a, b in zip(bounds, bounds[1:]))

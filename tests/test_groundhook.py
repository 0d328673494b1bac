"""The ground-hook / hybrid controller: added as one file (src/ridechaos/control/groundhook.py) and this test.

It is the proof that a controller needs nothing else: its configuration keys, the CLI's choices and the
full-car loop come from its declaration."""

import subprocess
import sys

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.config import ConfigError

# the law's wiring is the subject, not the kernel: the reference kernel, whose loops the FMU tests compile anyway
# (the register kernel of each loop is tested in tests/test_registers.py)
SHORT = {"road.frequency": 4.2, "control.on_periods": 10, "control.periods": 20, "control.output_stride": 1,
         "solver.trajectory": "exact"}


def _run(cfg, name):
    from ridechaos.control.closedloop import simulate_controlled

    return simulate_controlled(cfg, name, metrics=False)


def test_the_declaration_feeds_config_and_cli():
    cfg = rc.default_config()
    assert cfg.control.groundhook_c == 3000.0 and cfg.control.groundhook_blend == 0.0
    with pytest.raises(ConfigError, match="control.groundhook_blend"):
        cfg.replace({"control.groundhook_blend": 1.5})
    out = subprocess.run([sys.executable, "-m", "ridechaos.cli", "control", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert "groundhook" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "ridechaos.cli", "control", "--controller", "groundhok"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "groundhook" in bad.stderr and "Traceback" not in bad.stderr


def test_the_applied_force_is_the_law_of_the_recorded_states():
    """u_f = -c [a v_bf - (1 - a) v_f] evaluated by numpy on the run's own states (the law wired into the loop
    and its outputs; 1e-12 relative)."""
    cfg = rc.default_config().replace(SHORT | {"control.groundhook_blend": 0.3})
    run = _run(cfg, "groundhook")
    assert run.success
    on = run.t > run.t_on + 1e-9  # the sample at t_on itself is recorded before the switch-on
    y = run.y[on]
    v = cfg.vehicle
    c, a = cfg.control.groundhook_c, cfg.control.groundhook_blend
    cth = np.cos(y[:, 1])
    uf = -c * (a * (y[:, 4] - v.lf * cth * y[:, 5]) - (1 - a) * y[:, 6])
    ur = -c * (a * (y[:, 4] + v.lr * cth * y[:, 5]) - (1 - a) * y[:, 7])
    scale = np.max(np.abs(uf))
    assert scale > 10.0
    assert np.max(np.abs(run.output("u_f")[on] - uf)) <= 1e-12 * scale
    assert np.max(np.abs(run.output("u_r")[on] - ur)) <= 1e-12 * max(np.max(np.abs(ur)), 1.0)
    assert np.all(run.output("u_f")[run.t < run.t_on - 1e-9] == 0.0)


def test_blend_one_is_the_skyhook_law():
    """a = 1 is skyhook with c_sky = c: the same trajectory (1e-9 m, rounding only)."""
    cfg = rc.default_config().replace(SHORT | {"control.groundhook_blend": 1.0, "control.groundhook_c": 2500.0,
                                               "control.skyhook_c": 2500.0})
    g, s = _run(cfg, "groundhook"), _run(cfg, "skyhook")
    assert np.max(np.abs(g.y - s.y)) < 1e-9


def test_ground_hook_damps_the_wheel_hop():
    """At the front wheel-hop frequency (9.5 Hz, paper's Table 2: 9.4976 Hz) on a 5 mm road, ground-hook
    damping lowers the front tire-load fluctuation against the passive car, and a wrong sign would raise it:
    the RMS of N_f - mean over the last half is smaller by at least 20 %."""
    cfg = rc.default_config().replace({"road.frequency": 9.5, "road.amplitude": 0.005, "control.on_periods": 5,
                                       "control.periods": 80, "control.output_stride": 1,
                                       "control.groundhook_c": 1500.0, "solver.trajectory": "exact"})

    def fluctuation(run):
        n = run.output("tire_force_f")
        last = n[run.t >= run.t[-1] / 2 + run.t_on / 2]
        return float(np.std(last))

    gh, passive = fluctuation(_run(cfg, "groundhook")), fluctuation(_run(cfg, "passive"))
    assert gh < 0.8 * passive, (gh, passive)


@pytest.mark.slow
def test_full_car_loop_runs_it_and_equals_the_half_car():
    """The generic full-car loop (each side the law of its half car): equal tracks give the half-car loop's
    heave and pitch samples (1e-10), as for the paper's controllers (tests/test_robustness.py)."""
    from ridechaos.control.fullcar_loop import simulate_fullcar_controlled

    cfg = rc.default_config().replace(SHORT | {"control.groundhook_blend": 0.5})
    full = simulate_fullcar_controlled(cfg, "groundhook")
    half = _run(cfg, "groundhook")
    assert full.status.code == 0 and full.max_abs_roll == 0.0
    assert np.max(np.abs(full.strobe_y[:, :2] - half.strobe_y[:, :2])) < 1e-10

"""The chirp road: added as one file (src/ridechaos/roads/chirp.py) and this test.

It is the proof that a road kind needs nothing else: its keys, the ``road.kind`` choice, its non-periodic
handling and its extra output come from its declaration."""

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import ridechaos as rc
from ridechaos.config import ConfigError
from ridechaos.roads import make_road

from .conftest import LINEAR


def test_profile_and_rate_are_the_closed_form():
    """z_f = A sin(phi), phi = 2 pi (f0 t + (f1 - f0) t^2 / (2 Ts)) (held at f1 after Ts), rear at +alpha; the
    rate is the derivative (central differences, 1e-6 relative); f(t) = f0 + (f1 - f0) t / Ts."""
    cfg = rc.default_config().replace({"road.kind": "chirp", "road.chirp_f0": 0.5, "road.chirp_f1": 4.0,
                                       "road.chirp_duration": 20.0, "road.amplitude": 0.02})
    road = make_road(cfg)
    assert road.period is None
    t = np.linspace(-1.0, 30.0, 3101)
    f0, f1, ts, a, alpha = 0.5, 4.0, 20.0, 0.02, cfg.road.phase
    phi = np.where(t <= 0, 2 * np.pi * f0 * t, np.where(t <= ts, 2 * np.pi * (f0 * t + (f1 - f0) * t ** 2 / (2 * ts)),
                                                       2 * np.pi * ((f0 + f1) / 2 * ts + f1 * (t - ts))))
    out = road.evaluate(t)
    assert np.max(np.abs(out[:, 0] - a * np.sin(phi))) < 1e-12
    assert np.max(np.abs(out[:, 1] - a * np.sin(phi + alpha))) < 1e-12
    h = 1e-6
    fd = (road.evaluate(t + h) - road.evaluate(t - h)) / (2 * h)
    away = np.abs(t - ts) > 2 * h  # the frequency (not the phase) has a corner at Ts
    assert np.max(np.abs(fd[away, 0] - out[away, 2])) < 1e-6 * a * 2 * np.pi * f1
    assert np.max(np.abs(fd[away, 1] - out[away, 3])) < 1e-6 * a * 2 * np.pi * f1
    f = road.outputs(t)["road_frequency"][0]
    assert f[0] == f0 and f[-1] == f1 and f[np.searchsorted(t, 10.0)] == pytest.approx(f0 + (f1 - f0) * 0.5)


@pytest.mark.slow
def test_a_sweep_in_one_run_finds_the_body_resonance():
    """The linear car on a slow chirp 0.3 -> 3 Hz over 200 s: the body-heave envelope peaks where f(t) is near
    the heave natural frequency (paper's Table 2: 1.0750 Hz, the pitch mode 1.8234 Hz is the other body mode);
    within 0.2 Hz (the sweep rate 0.0135 Hz/s lags the peak by a fraction of the resonance width)."""
    cfg = rc.default_config().replace(LINEAR | {"road.kind": "chirp", "road.chirp_f0": 0.3, "road.chirp_f1": 3.0,
                                                "road.chirp_duration": 200.0, "road.amplitude": 0.005,
                                                "road.phase": 0.0})
    run = rc.simulate(cfg, duration=200.0, output_stride=10)
    assert run.success
    f = run.road_outputs()["road_frequency"][0]
    x = run.states[:, 0] - run.states[0, 0]
    window = max(1, int(round(2.0 / (run.time[1] - run.time[0]))))  # 2 s moving max |x_b|
    env = np.array([np.max(np.abs(x[max(0, i - window):i + 1])) for i in range(x.size)])
    f_peak = f[np.argmax(env)]
    assert abs(f_peak - 1.0750) < 0.2, f_peak


def test_it_needs_no_edit_elsewhere(tmp_path):
    """Its keys are validated, its kind is a choice, simulate writes road_frequency, and the commands that need
    a periodic road refuse it in one line."""
    with pytest.raises(ConfigError, match="road.chirp_f0"):
        rc.default_config().replace({"road.chirp_f0": -1.0})
    with pytest.raises(ConfigError, match="road.chirp_f1"):
        make_road(rc.default_config().replace({"road.kind": "chirp", "road.chirp_f0": 2.0, "road.chirp_f1": 2.0}))
    nc = tmp_path / "chirp.nc"
    out = subprocess.run([sys.executable, "-m", "ridechaos.cli", "simulate", "--set", "road.kind=chirp",
                          "--duration", "5", "--out", str(nc)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        assert ds["road_frequency"].attrs["units"] == "Hz"
        assert float(ds["road_frequency"][0]) == 1.0 and math.isclose(float(ds["road_frequency"][-1]),
                                                                       1.0 + 5.0 * 5.0 / 60.0, rel_tol=1e-9)
    bad = subprocess.run([sys.executable, "-m", "ridechaos.cli", "sweep", "--set", "road.kind=chirp"],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr

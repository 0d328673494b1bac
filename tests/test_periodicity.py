"""Period detection of stroboscopic samples: constructed period-1/2/3 orbits, a rotation, failures."""

import math

import numpy as np
import pytest

from ridechaos.analysis.periodicity import PeriodResult, detect_period

RNG = np.random.default_rng(42)
M = 200


def orbit(points, m=M, noise=1e-12):
    """Cycle through `points` (rows) m times over, plus uniform noise of the given size."""
    pts = np.asarray(points, dtype=float)
    s = pts[np.arange(m) % len(pts)]
    return s + RNG.uniform(-noise, noise, s.shape)


def rotation(m=M, alpha=(math.sqrt(5) - 1) / 2):
    """Rotation by 2 pi alpha (golden mean: irrational) on the unit circle, embedded in 2-D."""
    phase = 2 * np.pi * alpha * np.arange(m)
    return np.column_stack([np.cos(phase), np.sin(phase)])


def test_period_2():
    s = orbit([[0.01, -0.3, 5.0], [0.02, 0.4, 5.0]])  # 3rd component constant: tau = atol there
    res = detect_period(s)
    assert res.success and res.period == 2, res.message
    # |noise difference| <= 2e-12 and every tau >= atol = 1e-9 (the constant component), so r_2 <= 2e-3 exactly
    assert res.residual <= 2e-3
    assert res.residuals.shape == (8,)
    assert res.residuals[0] > 1e5  # n = 1 mismatches by the full range
    assert res.residuals[3] <= 1.0  # period 2 is also period 4; the smallest is reported


def test_period_3():
    s = orbit([[1.0, 0.0], [0.2, 0.5], [-0.7, 0.1]])
    res = detect_period(s)
    assert res.success and res.period == 3
    assert np.all(res.residuals[[0, 1, 3, 4, 6, 7]] > 1.0) and res.residuals[5] <= 1.0


def test_constant_is_period_1():
    res = detect_period(np.full((50, 4), 0.123))
    assert res.success and res.period == 1 and res.residual == 0.0


def test_quasi_periodic_rotation_is_not_periodic():
    s = rotation()
    res = detect_period(s)
    assert res.success
    assert res.period == 0
    # smallest |s_{i+n} - s_i| = 2 sin(pi ||n alpha||), min over n <= 8 at n = 8: ||8 alpha|| = 0.0557, chord 0.35;
    # tau = 1e-9 + 1e-6 * 2 (range 2), so r_n >= 0.35 / 2e-6 > 1e5
    assert res.residual > 1e5
    assert res.residual == pytest.approx(float(np.min(res.residuals)), rel=1e-15)
    assert "not periodic" in res.message


def test_period_above_max_period_is_zero():
    s = orbit(np.arange(9.0)[:, None])  # period 9
    assert detect_period(s, max_period=8).period == 0
    assert detect_period(s, max_period=9).period == 9


def test_noise_above_tolerance_breaks_the_period():
    s = orbit([[0.0], [1.0]], noise=1e-4)  # noise 1e-4 >> tau = 1e-6
    assert detect_period(s).period == 0
    assert detect_period(s, rtol=1e-3).period == 2  # tau = 1e-3 > 2e-4 (two noisy samples)


def test_one_d_samples():
    s = orbit([[0.5], [0.1], [0.9], [0.3]])[:, 0]
    assert detect_period(s).period == 4


def test_too_few_samples():
    res = detect_period(orbit([[0.0], [1.0]], m=15), max_period=8)  # needs m >= 16
    assert not res.success
    assert res.period == 0
    assert "too few samples" in res.message and "16" in res.message
    assert res.residuals.shape == (8,)
    assert detect_period(orbit([[0.0], [1.0]], m=16), max_period=8).success


def test_absolute_tolerance_only():
    s = orbit([[0.0, 7.0], [1.0, 7.0]], noise=0.0)
    res = detect_period(s, rtol=0.0, atol=1e-12)  # constant 2nd component with tau = 1e-12
    assert res.period == 2 and res.residual == 0.0


@pytest.mark.parametrize("samples,kwargs,name", [
    (np.ones((4, 3, 2)), {}, "samples"),
    (np.full((20, 2), np.inf), {}, "samples"),
    (np.ones((0, 2)), {}, "samples"),
    (np.ones((20, 2)), {"max_period": 0}, "max_period"),
    (np.ones((20, 2)), {"max_period": 2.0}, "max_period"),
    (np.ones((20, 2)), {"rtol": -1e-6}, "rtol"),
    (np.ones((20, 2)), {"atol": np.nan}, "atol"),
    (np.ones((20, 2)), {"rtol": 0.0, "atol": 0.0}, "rtol and atol"),
])
def test_bad_input_raises(samples, kwargs, name):
    with pytest.raises(ValueError, match=name):
        detect_period(samples, **kwargs)


def test_to_dataset():
    res = detect_period(orbit([[0.0], [1.0]]))
    ds = res.to_dataset()
    np.testing.assert_array_equal(ds["residual"].values, res.residuals)
    np.testing.assert_array_equal(ds["n"].values, np.arange(1, 9))
    assert ds.attrs["period"] == 2 and ds.attrs["success"] == 1
    assert isinstance(res, PeriodResult)
    with pytest.raises(AttributeError):
        res.period = 3  # frozen

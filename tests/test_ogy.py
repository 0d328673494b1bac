"""OGY control: the Henon map's saddle (a textbook case) and the car's stroboscopic map."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

import ridechaos as rc
from ridechaos.control.ogy import ogy_gain, unstable_left_subspace


# --- OGY on a map (the theory's test bed; the car's OGY is control/ogy.py) ---------------------------


@dataclass
class MapControl:
    """An OGY-controlled orbit of a map: states, applied parameters, waiting time (None: never captured)."""

    x: np.ndarray
    p: np.ndarray
    waiting_time: int | None
    captured: bool


def control_map(f, x_star, K, p_max, x0, n: int, *, radius: float = math.inf, capture_tol: float = 1e-9,
                hold: int = 20) -> MapControl:
    """Iterate x_(k+1) = f(x_k, p_k) with p_k = -K (x_k - x*) when max|p_k| <= p_max and max|x_k - x*| <=
    radius (the activation region), else 0, for at most n iterations.  Captured: ``hold`` consecutive controlled iterates within ``capture_tol`` of x* (the run
    stops there); the waiting time is the iterate at which that final controlled stretch began."""
    x = np.array(x0, dtype=float)
    xs = [x.copy()]
    ps = []
    start = None
    near = 0
    for k in range(n):
        p = -K @ (x - x_star)
        if np.max(np.abs(p)) <= p_max and np.max(np.abs(x - x_star)) <= radius:
            if start is None:
                start = k
        else:
            p = np.zeros(K.shape[0])
            start = None
        ps.append(p)
        x = f(x, p)
        xs.append(x.copy())
        if not np.all(np.isfinite(x)):
            break
        near = near + 1 if (start is not None and np.max(np.abs(x - x_star)) < capture_tol) else 0
        if near >= hold:
            return MapControl(np.array(xs), np.array(ps), start, True)
    return MapControl(np.array(xs), np.array(ps).reshape(-1, K.shape[0]), None, False)


def henon(x, p, a: float = 1.4, b: float = 0.3):
    """The Henon map (Henon, Commun. Math. Phys. 50 (1976) 69) with the parameter a + p[0]."""
    return np.array([a + p[0] - x[0] ** 2 + b * x[1], x[0]])


def henon_fixed_point(a: float = 1.4, b: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x*, A = df/dx, B = df/da) at the saddle fixed point x = y = (-(1 - b) + sqrt((1 - b)^2 + 4 a)) / 2."""
    xs = (-(1 - b) + math.sqrt((1 - b) ** 2 + 4 * a)) / 2
    return np.array([xs, xs]), np.array([[-2 * xs, b], [1.0, 0.0]]), np.array([[1.0], [0.0]])

def test_ogy_gain_places_the_unstable_multiplier_at_zero():
    """Henon a = 1.4, b = 0.3: x* = (-(0.7) + sqrt(0.49 + 5.6)) / 2 = 0.88390, multipliers -1.92374, 0.15595;
    OGY moves the unstable one to 0 and keeps the stable one."""
    xs, A, B = henon_fixed_point()
    assert xs[0] == pytest.approx((-0.7 + math.sqrt(0.49 + 5.6)) / 2, rel=1e-15)
    K = ogy_gain(A, B)
    ev = np.sort(np.abs(np.linalg.eigvals(A - B @ K)))
    assert ev[0] < 1e-12 and ev[1] == pytest.approx(np.min(np.abs(np.linalg.eigvals(A))), rel=1e-12)
    Wu, Au = unstable_left_subspace(A)
    assert Wu.shape == (1, 2) and np.allclose(Wu @ A, Au @ Wu, atol=1e-14)


def test_ogy_on_the_henon_map_waiting_times():
    """From random points of the attractor the control always captures the saddle.  The chaotic orbit enters
    the activation region R (|p| <= p_max, |x - x*| <= r) at random, so the waiting time is exponential
    (Kolmogorov-Smirnov p > 0.01) with a mean proportional to 1 / mu(R), mu the natural measure of R (Kac's
    lemma; a fixed share of the entries captures): mean * mu(R) equal within 30 % for two regions (measured
    2.1 and 2.1 over 300 starts each)."""
    xs, A, B = henon_fixed_point()
    K = ogy_gain(A, B)
    x = np.array([0.1, 0.1])
    for _ in range(1000):
        x = henon(x, [0.0])
    pts = np.empty((200_000, 2))
    for i in range(pts.shape[0]):
        x = henon(x, [0.0])
        pts[i] = x
    rng = np.random.default_rng(1)
    products = []
    for p_max, r in ((0.02, 0.05), (0.01, 0.05)):
        inR = (np.abs((pts - xs) @ K.T).max(axis=1) <= p_max) & (np.abs(pts - xs).max(axis=1) <= r)
        mu = inR.mean()
        w = []
        for i in rng.choice(pts.shape[0], 150, replace=False):
            res = control_map(henon, xs, K, p_max, pts[i], 100_000, radius=r)
            assert res.captured and np.max(np.abs(res.x[-1] - xs)) < 1e-9
            assert np.max(np.abs(res.p)) <= p_max
            w.append(res.waiting_time)
        w = np.array(w, dtype=float)
        assert stats.kstest(w, "expon", args=(0, w.mean())).pvalue > 0.01
        products.append(w.mean() * mu)
    assert products[0] == pytest.approx(products[1], rel=0.3)


@pytest.mark.slow
def test_ogy_on_the_car():
    """4.2 Hz: OGY on the stroboscopic map with forces held over each period captures the period-1 UPO (the one
    Pyragas stabilises) after a few periods with p_max = 5 kN; with 300 N the chaotic orbit never comes close
    enough in 200 periods (its nearest approach to the UPO is 0.15 in max-norm), and the car stays chaotic."""
    from ridechaos.control.closedloop import simulate_controlled

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    r = simulate_controlled(cfg, "ogy")
    m = r.metrics
    assert m["strobe_converged"] and m["ogy_waiting_periods"] is not None and m["ogy_waiting_periods"] < 20
    lag = round(r.T / (r.t[1] - r.t[0]))
    assert np.max(np.abs(r.outputs[-lag:, 2:4])) < 1.0  # on the UPO the held force vanishes
    small = simulate_controlled(cfg.replace({"control.ogy_force_max": 300.0}), "ogy").metrics
    assert small["ogy_waiting_periods"] is None and not small["strobe_converged"]

"""Stability boundaries of a controlled orbit in two parameters: where a delayed feedback loop loses its orbit.

A non-invasive delayed feedback loop (Pyragas with tau = T: u = K [s(t - T) - s(t)] vanishes on every
T-periodic orbit) keeps the passive car's period-1 orbit x*(p) as its own, and changes only its stability.  The
loop's multipliers mu_i(p) are the eigenvalues of its discretised monodromy on that orbit
(:mod:`ridechaos.control.floquet`: the period map of the delay segment, leading ones by Arnoldi).  Control holds
where rho(p) = max_i |mu_i(p)| < 1, so the boundary of the region of control in two keys p = (p_1, p_2) is the
curve

    G(p) = rho(p) - 1 = 0.

It is followed by pseudo-arclength continuation of this one scalar equation in coordinates scaled by the box
(Allgower & Georg, Introduction to Numerical Continuation Methods, SIAM (2003), ch. 2): at a point, grad G by
central differences (four evaluations), the tangent orthogonal to it (its orientation kept), an Euler
predictor of arclength ds, and a secant corrector along grad G; ds grows after an easy step and halves after a
failed one.  Where a key moves the passive orbit (a road or car key, not a ``control.`` key), the orbit is
corrected at every evaluation by Newton shooting from the nearest one known (:func:`ridechaos.analysis.orbits.shoot`).

How control is lost is read from the critical multiplier mu_c (the largest) along the curve:

* ``flip``: mu_c = -1 (real): the loop's orbit period-doubles;
* ``neimark-sacker``: mu_c = exp(+-i theta): a torus (delay-induced oscillation) is born;
* ``fold``: mu_c = +1: unchanged by any delayed feedback, since K (1/mu - 1) = 0 at mu = 1 (the odd-number
  limitation, Nakajima, Phys. Lett. A 232 (1997) 207): the passive orbit's own fold.

Points where the critical multiplier changes are codimension-2 points of the boundary, where it has a corner
(the step round it looks for the boundary on a circle about the last point), located as the intersection of
its two branches: ``1:2 resonance`` (the Neimark-Sacker pair merges at -1 into the flip multiplier: theta -> pi),
``flip-neimark-sacker`` (a real -1 and a pair on the circle at once), ``double neimark-sacker`` (two pairs);
and on its Neimark-Sacker part the strong resonances ``1:3`` (theta = 2 pi / 3) and ``1:4`` (theta = pi / 2),
refined by the secant method (Kuznetsov, Elements of Applied Bifurcation Theory, 3rd ed., Springer (2004),
sec. 9.5).  For the exact stability domain of Pyragas control of a flip orbit see W. Just, T. Bernard,
M. Ostheimer, E. Reibold, H. Benner, Phys. Rev. Lett. 78 (1997) 203; tests/test_boundary.py checks the
continuation against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..analysis.continuation import secant_zero
from ..analysis.curves import Codim2Point, Curve, CurvesStudy, check_keys2
from ..config import Config, ConfigError

__all__ = ["BOUNDARY_KIND", "BoundaryProblem", "LoopBoundary", "boundary_study", "continue_boundary",
           "critical_kind"]

#: The ``Curve.kind`` of a stability boundary.
BOUNDARY_KIND = "stability-boundary"
#: A multiplier is real when |Im mu| <= REAL_TOL |mu| (a semisimple double real multiplier comes out of the
#: Arnoldi iteration with an imaginary part of the order of its tolerance).
REAL_TOL = 1e-4
#: The loop's orbit is the passive one when the period map moves its segment by at most this (scaled).
INVASIVE_TOL = 1e-4
#: Relative central-difference step of grad G (of the box widths).
EPS_GRAD = 1e-4
MAX_CORRECTOR = 12
GROW = 1.3
BISECTIONS = 30
#: A step that fails below CORNER_STEP ds looks for the boundary on a circle of radius ds round the last point
#: (CIRCLE_SAMPLES angles within +-CIRCLE_SPAN of the tangent).
CORNER_STEP = 1.0 / 16
#: At a refined change of the critical multiplier, a Neimark-Sacker angle within this of pi (0) names a 1:2
#: (1:1) resonance rather than two multipliers on the circle at once [rad].
RESONANCE_ANGLE = 0.05
CORNER_NEAR = 0.1
CIRCLE_SAMPLES = 17
CIRCLE_SPAN = math.radians(150.0)


def critical_kind(mu: np.ndarray) -> tuple[str, float]:
    """(kind, theta) of the largest multiplier of ``mu``: "flip" (real, negative), "fold" (real, positive) or
    "neimark-sacker" with theta = |arg mu| in (0, pi)."""
    m = mu[int(np.argmax(np.abs(mu)))]
    theta = abs(math.atan2(m.imag, m.real))
    if abs(m.imag) <= REAL_TOL * abs(m):
        return ("flip", math.pi) if m.real < 0 else ("fold", 0.0)
    return "neimark-sacker", theta


@dataclass
class _Point:
    s: np.ndarray  # scaled parameters
    g: float
    mu: np.ndarray
    x: np.ndarray
    kind: str
    theta: float


class BoundaryProblem:
    """G(p) = max |mu(p)| - 1 of an ``evaluate(p, x_guess) -> (mu, x)`` (or None where it fails: no orbit, a
    failed run), with the orbit x of the nearest point known as its guess."""

    def __init__(self, evaluate, scale: np.ndarray):
        self.evaluate = evaluate
        self.scale = np.asarray(scale, dtype=float)
        self.calls = 0

    def point(self, s: np.ndarray, x_guess) -> _Point | None:
        self.calls += 1
        r = self.evaluate(s * self.scale, x_guess)
        if r is None:
            return None
        mu, x = r
        mu = np.asarray(mu, dtype=complex)
        if mu.size == 0 or not np.all(np.isfinite(mu)):
            return None
        kind, theta = critical_kind(mu)
        return _Point(np.array(s, dtype=float), float(np.max(np.abs(mu)) - 1.0), mu, x, kind, theta)

    def gradient(self, q: _Point) -> np.ndarray | None:
        d = np.zeros(2)
        for i in range(2):
            e = np.zeros(2)
            e[i] = EPS_GRAD
            a, b = self.point(q.s + e, q.x), self.point(q.s - e, q.x)
            if a is None or b is None:
                return None
            d[i] = (a.g - b.g) / (2 * EPS_GRAD)
        return d if np.all(np.isfinite(d)) and np.linalg.norm(d) > 0 else None

    def correct(self, s0: np.ndarray, n: np.ndarray, x_guess, tol: float, g0: _Point | None = None):
        """The zero of G on the line s0 + alpha n (|n| = 1), secant in alpha from the linear estimate; None if
        it does not converge."""
        a0 = self.point(s0, x_guess) if g0 is None else g0
        if a0 is None:
            return None
        if abs(a0.g) <= tol:
            return a0
        slope = self._slope
        alpha = -a0.g / slope
        a_prev, g_prev = 0.0, a0.g
        x = a0.x
        for _ in range(MAX_CORRECTOR):
            q = self.point(s0 + alpha * n, x)
            if q is None:
                return None
            if abs(q.g) <= tol:
                return q
            if q.g == g_prev:
                return None
            alpha, a_prev, g_prev = alpha - q.g * (alpha - a_prev) / (q.g - g_prev), alpha, q.g
            x = q.x
            if not math.isfinite(alpha):
                return None
        return None


def _in_box(s, box_s):
    return all(lo <= v <= hi for v, (lo, hi) in zip(s, box_s))


def continue_boundary(evaluate, p0, *, keys=("p1", "p2"), box, scale=None, ds: float = 0.02,
                      ds_min: float = 1e-5, ds_max: float = 0.05, max_points: int = 200, tol: float = 1e-7,
                      both: bool = True, fix: int = 1, refine: bool = True) -> Curve:
    """Continue the stability boundary G(p) = max |mu(p)| - 1 = 0 through (near) p0 = (p_1, p_2).

    ``evaluate(p, x_guess) -> (mu, x)`` gives the loop's leading multipliers at p and the orbit it used (or
    None); ``box`` = ((lo_1, hi_1), (lo_2, hi_2)) bounds the curve, ``scale`` (2,) the parameters (default the
    box's widths); ``ds`` is in scaled units.  The start is corrected with p[``fix``] held.  Returns a
    :class:`~ridechaos.analysis.curves.Curve` of kind ``"stability-boundary"`` whose ``critical`` holds the
    critical multiplier's kind at each point and ``angle`` its argument theta [rad].
    """
    box = tuple((float(a), float(b)) for a, b in box)
    S = np.array([b - a for a, b in box], dtype=float) if scale is None else np.asarray(scale, dtype=float)
    if not np.all(np.isfinite(S)) or np.any(S <= 0):
        raise ConfigError("box: needs two finite ranges lo < hi (or a positive scale)")
    box_s = [(a / s, b / s) for (a, b), s in zip(box, S)]
    prob = BoundaryProblem(evaluate, S)
    empty = Curve(BOUNDARY_KIND, tuple(keys), 1, np.empty((0, 2)), np.empty((0, 0)), np.empty((0, 0), complex),
                  np.empty(0, bool), [], False, "", critical=np.empty(0, dtype="<U16"), angle=np.empty(0))
    s0 = np.asarray(p0, dtype=float) / S
    q0 = prob.point(s0, None)
    if q0 is None:
        empty.message = "the loop cannot be evaluated at the start (no orbit, or a failed run)"
        return empty
    grad = prob.gradient(q0)
    if grad is None:
        empty.message = "the stability test has no gradient at the start"
        return empty
    e = np.zeros(2)
    e[1 - fix] = 1.0  # the free parameter's direction
    if abs(grad[1 - fix]) < 1e-12 * np.linalg.norm(grad):
        empty.message = f"the stability test does not depend on {keys[1 - fix]} at the start"
        return empty
    prob._slope = grad[1 - fix]
    start = prob.correct(s0, e, q0.x, tol, q0)
    if start is None:
        empty.message = "no stability boundary at the start: the corrector did not converge"
        return empty
    kw = dict(box_s=box_s, ds=ds, ds_min=ds_min, ds_max=ds_max, max_points=max_points, tol=tol)
    g = prob.gradient(start)
    if g is None:
        empty.message = "the stability test has no gradient at the start"
        return empty
    tau = np.array([-g[1], g[0]]) / np.linalg.norm(g)
    if tau[fix] < 0:  # forward: the held parameter increasing
        tau = -tau
    fwd, fmsg = _one_way(prob, start, g, tau, **kw)
    pts, messages = fwd, [f"forward: {fmsg}"]
    if both and not fmsg.startswith("the curve closed"):
        bwd, bmsg = _one_way(prob, start, g, -tau, **kw)
        pts = bwd[:0:-1] + fwd
        messages.append(f"backward: {bmsg}")
    P = np.array([q.s * S for q in pts])
    nx = max((0 if q.x is None else np.size(q.x)) for q in pts)
    X = np.array([np.full(nx, np.nan) if q.x is None else np.asarray(q.x, float) for q in pts]).reshape(len(pts), nx)
    nm = max(q.mu.size for q in pts)
    MU = np.full((len(pts), nm), np.nan + 0j)
    for i, q in enumerate(pts):
        MU[i, :q.mu.size] = q.mu
    codim2 = _codim2(prob, pts, S, tol, refine)
    return Curve(BOUNDARY_KIND, tuple(keys), 1, P, X, MU, np.zeros(len(pts), bool), codim2, True,
                 "; ".join(messages), critical=np.array([q.kind for q in pts], dtype="<U16"),
                 angle=np.array([q.theta for q in pts]))


def _one_way(prob: BoundaryProblem, start: _Point, g: np.ndarray, tau: np.ndarray, *, box_s, ds, ds_min, ds_max,
             max_points, tol):
    pts = [start]
    q, grad, t = start, g, tau
    h = ds
    cornered = False  # the step round a corner is tried once per point
    while len(pts) < max_points:
        pred = q.s + h * t
        n = grad / np.linalg.norm(grad)
        prob._slope = float(np.linalg.norm(grad))
        c = prob.correct(pred, n, q.x, tol)
        ok = c is not None and np.linalg.norm(c.s - pred) <= 0.5 * h
        if ok:
            gn = prob.gradient(c)
            ok = gn is not None
        if ok:
            tn = np.array([-gn[1], gn[0]]) / np.linalg.norm(gn)
            if tn @ t < 0:
                tn = -tn
            ok = tn @ t > 0.9  # no turn sharper than ~25 degrees in one step
        if not ok and h < CORNER_STEP * ds and not cornered:  # a corner: step round it
            cornered = True
            c = _around(prob, q, t, ds, tol)
            if c is not None:
                gn = prob.gradient(c)
                if gn is not None:
                    tn = np.array([-gn[1], gn[0]]) / np.linalg.norm(gn)
                    if tn @ (c.s - q.s) < 0:
                        tn = -tn
                    ok, h = True, ds
        if not ok:
            h *= 0.5
            if h < ds_min:
                return pts, f"the corrector failed (step below {ds_min:g}) at p = {_fmt(q.s * prob.scale)}"
            continue
        if not _in_box(c.s, box_s):
            return pts, f"left the box at p = {_fmt(c.s * prob.scale)}"
        pts.append(c)
        if len(pts) > 3 and np.linalg.norm(c.s - start.s) < 0.75 * h:
            return pts, "the curve closed"
        q, grad, t = c, gn, tn
        cornered = False
        h = min(ds_max, h * GROW)
    return pts, f"stopped after {max_points} points"


def _around(prob: BoundaryProblem, q: _Point, t: np.ndarray, r: float, tol: float) -> _Point | None:
    """The boundary's next point on the circle of radius r round q, where the boundary has a corner: G sampled
    at CIRCLE_SAMPLES angles within +-150 degrees of the tangent t, the sign change nearest t refined by the
    secant method in the angle (None if there is none)."""
    base = math.atan2(t[1], t[0])
    angles = np.linspace(-CIRCLE_SPAN, CIRCLE_SPAN, CIRCLE_SAMPLES)

    def at(phi, x):
        return prob.point(q.s + r * np.array([math.cos(base + phi), math.sin(base + phi)]), x)

    vals = [at(phi, q.x) for phi in angles]
    order = np.argsort(np.abs(angles[:-1] + angles[1:]))  # the sign changes nearest the tangent first
    for i in order:
        a, b = vals[i], vals[i + 1]
        if a is None or b is None or a.g * b.g > 0:
            continue
        lo, hi = float(angles[i]), float(angles[i + 1])

        def phi(sg, lo=lo, a=a):
            z = a if sg == 0.0 else at(lo + sg, a.x)
            return None if z is None else (z.g, z)

        z = secant_zero(phi, hi - lo, 1e-10)
        if z is not None and abs(z.g) <= 100 * tol:
            return z
    return None


def _fmt(p):
    return f"({p[0]:.6g}, {p[1]:.6g})"


def _codim2(prob: BoundaryProblem, pts: list, S: np.ndarray, tol: float, refine: bool) -> list:
    """The changes of the critical multiplier between consecutive points (bisection on the boundary between
    them), and the 1:3 and 1:4 resonances on the Neimark-Sacker parts (secant in theta)."""
    out = []
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        if a.kind != b.kind or (a.kind == b.kind == "neimark-sacker" and _pair_jump(a, b)):
            r = _corner(prob, pts, i, tol) if refine else None
            z = None if r is None else (r[0], r[1])
            kinds = {a.kind, b.kind}
            ns = a if a.kind == "neimark-sacker" else b
            theta = ns.theta if r is None or r[4] is None else r[4]  # the pair's angle at the corner
            if kinds == {"flip", "neimark-sacker"}:
                # 1:2: the pair meets -1 where the flip multiplier is (its angle -> pi like a square root)
                name = "1:2 resonance" if theta > math.pi - RESONANCE_ANGLE else "flip-neimark-sacker"
            elif kinds == {"neimark-sacker"}:
                name = "double neimark-sacker"
            elif kinds == {"fold", "neimark-sacker"}:
                name = "1:1 resonance" if theta < RESONANCE_ANGLE else "fold-neimark-sacker"
            else:
                name = "fold-flip"
            where = z if z is not None else (0.5 * (a.s + b.s), a.x)
            out.append(Codim2Point(name, where[0] * S, _x(where[1]), i, z is not None))
        elif a.kind == b.kind == "neimark-sacker":
            for name, theta in (("1:3 resonance", 2 * math.pi / 3), ("1:4 resonance", math.pi / 2)):
                if (a.theta - theta) * (b.theta - theta) < 0:
                    z = _secant_theta(prob, a, b, theta, tol) if refine else None
                    w = (a.theta - theta) / (a.theta - b.theta)
                    where = z if z is not None else (a.s + w * (b.s - a.s), a.x)
                    out.append(Codim2Point(name, where[0] * S, _x(where[1]), i, z is not None))
    return out


def _x(x):
    return np.empty(0) if x is None else np.asarray(x, dtype=float).copy()


def _pair_jump(a: _Point, b: _Point) -> bool:
    """Another pair took over: the critical angle jumps by more than the step could move it."""
    return abs(a.theta - b.theta) > 0.5


def _normal(prob, a: _Point):
    """The unit normal of the boundary at a (None without a gradient); sets the corrector's slope."""
    g = prob.gradient(a)
    if g is None:
        return None
    prob._slope = float(np.linalg.norm(g))
    return g / prob._slope


def _on_boundary(prob, a: _Point, b: _Point, w: float, n, tol: float):
    """The boundary point between a and b at fraction w of the chord, corrected along the normal n."""
    return prob.correct(a.s + w * (b.s - a.s), n, a.x, tol)


def _line_point(prob, a: _Point, d: np.ndarray, w: float, tol: float):
    """The boundary point near a + w d on the branch through a (corrected normal to the chord d)."""
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    g = prob.gradient(a)
    if g is None:
        return None
    prob._slope = float(g @ n)
    if prob._slope == 0.0:
        return None
    q = prob.correct(a.s + w * d, n, a.x, tol)
    return q if q is not None and q.kind == a.kind else None


def _corner(prob, pts: list, i: int, tol: float):
    """Where the critical multiplier changes between pts[i] and pts[i + 1]: the corner of the boundary, the
    intersection of its two branches.  Each branch is replaced by its chord through the two points nearest the
    corner, the chords are intersected, and a new point of each branch is put half-way to that intersection,
    until the two branches' points meet (to 1e-9 in scaled units), or until the points so near the corner no
    longer tell their kinds apart (a degenerate multiplier there) and the branches' points are within CORNER_NEAR
    of the first distance (then the corner is good to about the curvature times that distance squared).  Returns (s, x, a, b, theta) or None: a and b the branches' last points, theta the
    Neimark-Sacker angle at the corner, extrapolated from that branch's approach ((pi - theta)^2 and theta^2 are
    linear in the distance at a 1:2 and a 1:1 resonance), or None without a Neimark-Sacker branch."""
    if i < 1 or i + 2 >= len(pts):
        return None
    a1, a2, b1, b2 = pts[i - 1], pts[i], pts[i + 1], pts[i + 2]
    d0 = float(np.linalg.norm(a2.s - b1.s))
    seq = {"a": [a1, a2], "b": [b2, b1]}
    c, done = None, False
    for _ in range(BISECTIONS):
        da, db = a2.s - a1.s, b2.s - b1.s
        Mx = np.column_stack([da, -db])
        if abs(np.linalg.det(Mx)) < 1e-14 * np.linalg.norm(da) * np.linalg.norm(db):
            break
        u = np.linalg.solve(Mx, b1.s - a2.s)
        c = a2.s + u[0] * da
        if np.linalg.norm(a2.s - b1.s) < 1e-9:
            done = True
            break
        na = _line_point(prob, a2, c - a2.s, 0.5, tol) if np.linalg.norm(c - a2.s) > 0 else a2
        nb = _line_point(prob, b1, c - b1.s, 0.5, tol) if np.linalg.norm(c - b1.s) > 0 else b1
        if na is None or nb is None:
            done = np.linalg.norm(a2.s - b1.s) < CORNER_NEAR * d0
            break
        a1, a2, b2, b1 = a2, na, b1, nb
        seq["a"].append(na)
        seq["b"].append(nb)
    if c is None or not done:
        return None
    theta = None
    for side in ("a", "b"):
        q = seq[side]
        if q[-1].kind == "neimark-sacker" and len(q) >= 2:
            (p1, p2) = q[-2], q[-1]
            r1, r2 = float(np.linalg.norm(p1.s - c)), float(np.linalg.norm(p2.s - c))
            if r1 == r2:
                continue

            def extrapolate(v1, v2):
                return v2 - r2 * (v2 - v1) / (r2 - r1)

            near_pi = extrapolate((math.pi - p1.theta) ** 2, (math.pi - p2.theta) ** 2)
            near_0 = extrapolate(p1.theta ** 2, p2.theta ** 2)
            theta = math.pi - math.sqrt(max(near_pi, 0.0)) if near_pi < near_0 else math.sqrt(max(near_0, 0.0))
    return c, a2.x, a2, b1, theta


def _secant_theta(prob, a: _Point, b: _Point, theta: float, tol: float):
    L = float(np.linalg.norm(b.s - a.s))
    n = _normal(prob, a)
    if n is None:
        return None

    def phi(sigma):
        q = a if sigma == 0.0 else (b if sigma == L else _on_boundary(prob, a, b, sigma / L, n, tol))
        return None if q is None else (q.theta - theta, (q.s, q.x))

    return secant_zero(phi, L, 1e-9)


class LoopBoundary:
    """``evaluate(p, x_guess)`` for a controller's loop on the half car of ``config`` with ``keys = p``: the
    passive period-1 orbit (Newton from ``x_guess``, or the one given at construction), then the loop's ``k``
    leading multipliers on it.  Returns None where there is no orbit, the run fails, or the loop is invasive
    there (its period map moves the passive orbit's segment: the largest such move is kept in ``invasive``)."""

    def __init__(self, config: Config, controller: str, keys, x0: np.ndarray, *, k: int = 6):
        check_keys2(keys)
        self.config, self.controller, self.keys, self.k = config, controller, tuple(keys), int(k)
        self.moves_orbit = [not key.startswith("control.") for key in keys]
        self.x0 = np.asarray(x0, dtype=float)
        self.invasive = 0.0

    def cfg(self, p) -> Config:
        return self.config.replace({self.keys[0]: float(p[0]), self.keys[1]: float(p[1])})

    def orbit(self, cfg: Config, x_guess):
        from ..analysis.orbits import shoot
        from ..models.halfcar import HalfCar

        x = self.x0 if x_guess is None else np.asarray(x_guess, dtype=float)
        if not any(self.moves_orbit):
            return self.x0
        model = HalfCar.from_config(cfg)
        if model.road.period is None:
            raise ConfigError(f"road.kind: boundaries need a periodic road, got {cfg.road.kind!r}")
        orb = shoot(model.system, x, period=model.road.period, steps_per_period=cfg.solver.steps_per_period)
        return orb.x0 if orb.success else None

    def __call__(self, p, x_guess):
        from .floquet import segment_multipliers, upo_segment_loop

        try:
            cfg = self.cfg(p)
            x = self.orbit(cfg, x_guess)
        except ConfigError:
            return None  # a parameter outside its valid range (a negative gain or mass): no point there
        if x is None:
            return None
        loop, y, t0, N = upo_segment_loop(cfg, x, self.controller)
        try:
            r = segment_multipliers(loop.system, loop.H, y, t0, loop.h, N, k=self.k)
        except (FloatingPointError, ArithmeticError, ValueError):
            return None
        if r.residual > INVASIVE_TOL:
            self.invasive = max(self.invasive, r.residual)
            return None
        return r.multipliers, x


def _scan_starts(evaluate, x_key_values: np.ndarray, y0: float, x_guess):
    """Sign changes of G along the scan (x, y0), each refined by the secant method in x: [(p, x_orbit)]."""
    pts = []
    xg = x_guess
    for v in x_key_values:
        r = evaluate(np.array([v, y0]), xg)
        if r is None:
            pts.append(None)
            continue
        mu, xg = r
        pts.append((float(np.max(np.abs(mu)) - 1.0), xg))
    out = []
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        if a is None or b is None or a[0] * b[0] > 0:
            continue
        L = float(x_key_values[i + 1] - x_key_values[i])

        def phi(s, i=i, a=a):
            if s == 0.0:
                return a[0], (x_key_values[i], a[1])
            r = evaluate(np.array([x_key_values[i] + s, y0]), a[1])
            return None if r is None else (float(np.max(np.abs(r[0])) - 1.0), (x_key_values[i] + s, r[1]))

        z = secant_zero(phi, L, 1e-9)
        if z is not None:
            out.append((np.array([z[0], y0]), z[1]))
    return out


def boundary_study(config: Config, controller: str = "pyragas", *, x: str = "control.pyragas_kv_pitch",
                   y: str = "road.frequency", x_range=None, y_range=None, start: float | None = None,
                   stop: float | None = None, scan_points: int = 13, max_points: int = 200, ds: float = 0.02,
                   ds_max: float = 0.05, tol: float = 1e-7, k: int = 6) -> CurvesStudy:
    """The stability boundaries of ``controller``'s loop on the passive period-1 orbit in (``x``, ``y``).

    Starts: the sign changes of max |mu| - 1 on ``scan_points`` values of ``x`` from ``start`` to ``stop``
    (default the ends of ``x_range``) at the configured ``y``, on the period-1 orbit the configured loop
    settles on (a controlled run, then Newton on the passive map); each start is followed both ways inside
    ``x_range`` x ``y_range`` (default [start, stop] and 0.9 to 1.1 times the configured ``y``).
    Raises ConfigError for an invasive loop or an unusable key, RunFailed when no period-1 orbit is found.
    """
    from ..analysis.orbits import RunFailed, find_periodic_orbit
    from .closedloop import simulate_controlled

    if config.solver.method != "rk4":
        raise ConfigError("solver.method: the loop's multipliers need the fixed-step rk4 solver")
    check_keys2((x, y))
    y0 = float(config[y])
    lo = start if start is not None else (x_range[0] if x_range is not None else None)
    hi = stop if stop is not None else (x_range[1] if x_range is not None else None)
    if lo is None or hi is None:
        raise ConfigError("--start/--stop: a boundary scan needs the range of --x (or --x-range)")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo != hi):
        raise ConfigError(f"--start/--stop: need two different finite values, got {lo!r} {hi!r}")
    xr_ = tuple(x_range) if x_range is not None else (min(lo, hi), max(lo, hi))
    yr_ = tuple(y_range) if y_range is not None else tuple(sorted((0.9 * y0, 1.1 * y0)))
    for name, (a, b) in (("--x-range", xr_), ("--y-range", yr_)):
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ConfigError(f"{name}: needs two finite values lo < hi, got {a!r} {b!r}")
    if scan_points < 2:
        raise ConfigError(f"scan_points: must be >= 2, got {scan_points!r}")
    cfg0 = config.replace({x: float(lo)})
    # the orbit the configured loop settles on (at the scan's start where --x moves the orbit)
    run = simulate_controlled(config if x.startswith("control.") else cfg0, controller, metrics=False)
    guess = run.strobe_y[-1, :8] if run.success else None
    orb = find_periodic_orbit(cfg0, guess=guess)
    if not orb.success:
        raise RunFailed(f"no period-1 orbit at {x} = {lo:g} to start the scan from ({orb.message})")
    ev = LoopBoundary(config, controller, (x, y), orb.x0, k=k)
    starts_found = _scan_starts(ev, np.linspace(lo, hi, scan_points), y0, orb.x0)
    if ev.invasive and not starts_found:
        raise ConfigError(f"--controller {controller}: the loop is invasive on the passive orbit (its period map "
                          f"moves it by {ev.invasive:.2g}): boundaries need a non-invasive loop, such as pyragas "
                          f"with control.tau = 0 (the forcing period)")
    curves, starts = [], []
    S = np.array([xr_[1] - xr_[0], yr_[1] - yr_[0]])
    for p, xo in starts_found:
        st = {"kind": BOUNDARY_KIND, "p": [float(p[0]), float(p[1])], "curve": None}
        starts.append(st)
        for i, c in enumerate(curves):
            if c.p.shape[0] and np.min(np.linalg.norm((c.p - p) / S, axis=1)) < 2 * ds_max:
                st["curve"] = i
                break
        if st["curve"] is None:
            st["curve"] = len(curves)
            ev.x0 = np.asarray(xo, dtype=float)
            curves.append(continue_boundary(ev, p, keys=(x, y), box=(xr_, yr_), ds=ds, ds_max=ds_max,
                                            max_points=max_points, tol=tol, fix=1))
    return CurvesStudy((x, y), curves, starts)

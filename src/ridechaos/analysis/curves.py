"""Two-parameter continuation of fold, period-doubling and Neimark-Sacker curves of period-k orbits, with their
codimension-2 points.

A period-k point x of the map P_p (the stroboscopic map of a T-periodically forced flow, ``FlowMap``, or any
map, ``DiscreteMap``; :mod:`ridechaos.analysis.continuation`) undergoes a codimension-1 bifurcation where the
matrix A(M) of its monodromy M = D_x P_p^k(x) is singular:

* fold (a multiplier +1): A = M - I;
* period doubling (a multiplier -1): A = M + I;
* Neimark-Sacker (a pair mu_1 mu_2 = 1): A = M (.) M - I, the second compound (bialternate) matrix M (.) M,
  whose eigenvalues are the products mu_i mu_j (i < j): its n(n - 1)/2 x n(n - 1)/2 entries are the 2 x 2
  minors of M.  A pair with product 1 is a Neimark-Sacker pair e^(+-i theta) or a *neutral saddle*
  (mu, 1/mu real); the curve passes from one to the other at the strong resonances 1:1 and 1:2.

With two parameters p = (p_1, p_2) the unknowns z = (x, p) in R^(n+2) solve the n + 1 equations

    P_p^k(x) - x = 0,    g(x, p) = 0,

where g is the *minimally augmented* test function (Govaerts 2000, ch. 4; Govaerts, Khoshsiar Ghaziani,
Kuznetsov & Meijer 2007): with border vectors b, c (the previous point's left and right null vectors),

    [ A    b ] [ v ]   [ 0 ]          [ A^T  c ] [ w ]   [ 0 ]
    [ c^T  0 ] [ g ] = [ 1 ],         [ b^T  0 ] [ g ] = [ 1 ],

g = 0 exactly where A is singular, and v, w are then its right and left null vectors.  Its derivatives are
g_z = -w^T A_z v.  For the fold and the doubling A_z v = D_z(M) v, obtained without second derivatives of the
flow: D_x(M) v, the matrix of D^2 P[v, .], is the central difference of M along v (two monodromies), and
D_p(M) v the central difference in p, which also gives G_p.  For the Neimark-Sacker curve g_z is the central
difference of g itself (2 (n + 2) monodromies a Newton step).  The curve is followed by pseudo-arclength
continuation in scaled coordinates z / S (the parameters scaled by their ranges), with the predictor along
the null vector of the (n + 1) x (n + 2) Jacobian and a Newton corrector orthogonal to it; the borders are
updated after every point.

Codimension-2 points are the sign changes of test functions along a curve, refined by the secant method in
arclength as :mod:`ridechaos.analysis.continuation` refines the codimension-1 points (Kuznetsov 2004,
sec. 9.5 and 9.6; Govaerts et al. 2007, table 1):

With v and w of unit length (not w^T v = 1), the cusp and doubling tests below are the normal-form coefficients
times w^T v: the same zeros, without their poles at the 1:1 and 1:2 resonances where w^T v -> 0.

* on a fold curve: *cusp*, the normal-form coefficient a = w^T D^2P[v, v] / 2 (w^T v = 1) vanishes;
  *fold-flip*, det(M + I) changes sign (a second multiplier crosses -1); *1:1 resonance*, w^T v = 0 (a
  Jordan block at +1);
* on a period-doubling curve: *generalised period doubling*, the normal-form coefficient
  c = (1/6) w^T [C(v, v, v) + 3 B(v, (I - M)^(-1) B(v, v))] (w^T v = 1) vanishes (B = D^2P, C = D^3P, the
  latter by central differences of P); *fold-flip*, det(M - I) changes sign; *1:2 resonance*, w^T v = 0;
* on a Neimark-Sacker curve, with kappa = (mu_1 + mu_2) / 2 of the pair with product 1 (cos theta on the
  Neimark-Sacker part): *1:1 resonance* at kappa = 1, *1:2* at kappa = -1, *1:3* at kappa = -1/2, *1:4* at
  kappa = 0.

A sign change counts only where it persists (the neighbouring points on each side share its signs): a test
that flips back and forth between consecutive points is noise, as on an orbit where the map is only piecewise
smooth (a tire lifting off, a stop engaging), whose second and third derivatives jump.

References
----------
W. Govaerts, Numerical Methods for Bifurcations of Dynamical Equilibria, SIAM (2000), doi:10.1137/1.9780898719543.
W. Govaerts, R. Khoshsiar Ghaziani, Yu. A. Kuznetsov, H. G. E. Meijer, Numerical methods for two-parameter
local bifurcation analysis of maps, SIAM J. Sci. Comput. 29 (2007) 2644-2667, doi:10.1137/060653858.
Yu. A. Kuznetsov, Elements of Applied Bifurcation Theory, 3rd ed., Springer (2004), ch. 9 and 10.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import SCHEMA, Config, ConfigError
from .continuation import FlowMap, _as_map, _eig, secant_zero

__all__ = ["CURVE_KINDS", "Codim2Point", "Curve", "CurvesStudy", "branch_from_dataset", "continue_curve",
           "car_builder2", "check_keys2", "curves_study", "second_compound"]

#: The codimension-1 curves and their short names.
CURVE_KINDS = {"fold": "fold", "pd": "period-doubling", "ns": "neimark-sacker"}
MAX_CORRECTOR = 10
EASY_ITERATIONS = 3
GROW = 1.3
MAX_REFINE = 40
REFINE_RTOL = 1e-9
#: Relative central-difference steps: in the state along v (second derivatives) and in the parameters.
EPS_X = 1e-5
EPS_P = 1e-6
#: Relative step of the third derivative C(v, v, v) (the doubling's cubic coefficient; with Richardson).
EPS_C = 1e-3


def second_compound(M: np.ndarray) -> np.ndarray:
    """The second compound (bialternate) matrix of M (n, n): the 2 x 2 minors M[[i, j]][:, [k, l]] for i < j,
    k < l in lexicographic order, (n(n - 1)/2, n(n - 1)/2); its eigenvalues are mu_i mu_j, i < j."""
    n = M.shape[0]
    i, j = np.triu_indices(n, 1)
    return M[np.ix_(i, i)] * M[np.ix_(j, j)] - M[np.ix_(i, j)] * M[np.ix_(j, i)]


def _test_matrix(kind: str, M: np.ndarray) -> np.ndarray:
    if kind == "fold":
        return M - np.eye(M.shape[0])
    if kind == "period-doubling":
        return M + np.eye(M.shape[0])
    C = second_compound(M)
    return C - np.eye(C.shape[0])


def _bordered(A, b, c):
    """(v, w, g) of the bordered systems of the module docstring; None if they are singular."""
    m = A.shape[0]
    B = np.zeros((m + 1, m + 1))
    B[:m, :m] = A
    B[:m, m] = b
    B[m, :m] = c
    e = np.zeros(m + 1)
    e[m] = 1.0
    try:
        s = np.linalg.solve(B, e)
        t = np.linalg.solve(B.T, e)
    except np.linalg.LinAlgError:
        return None
    return s[:m], t[:m], float(s[m])


def _resonance_kappa(mu: np.ndarray) -> float:
    """kappa = (mu_i + mu_j) / 2 of the pair whose product is nearest 1 (real for a complex pair or a neutral
    saddle)."""
    best, kap = math.inf, math.nan
    for a in range(mu.size):
        for b in range(a + 1, mu.size):
            d = abs(mu[a] * mu[b] - 1.0)
            if d < best:
                best, kap = d, float(np.real(mu[a] + mu[b]) / 2)
    return kap


@dataclass(frozen=True)
class Codim2Point:
    """A codimension-2 point on a curve: ``kind`` (cusp, fold-flip, 1:1 resonance, 1:2 resonance, 1:3
    resonance, 1:4 resonance, generalised period doubling), the parameters ``p`` (2,), the state ``x`` and
    the curve point just before it (``index``); ``refined``: located by the secant refinement."""

    kind: str
    p: np.ndarray
    x: np.ndarray
    index: int
    refined: bool

    def as_dict(self, keys) -> dict:
        return {"kind": self.kind, keys[0]: float(self.p[0]), keys[1]: float(self.p[1]), "index": self.index,
                "refined": self.refined}


@dataclass
class Curve:
    """A continued curve of codimension-1 points of period-k orbits in two parameters.

    Attributes
    ----------
    kind : str
        "fold", "period-doubling" or "neimark-sacker".
    keys : (str, str)
        The two parameters.
    k : int
        The orbits' period [forcing periods, or map iterations].
    p : (m, 2) array
        The parameters along the curve, in arclength order.
    x : (m, n) array
        The orbit's point (a forced flow: the state at phase 0).
    multipliers : (m, n) complex array, largest modulus first.
    neutral_saddle : (m,) bool array
        Neimark-Sacker curves: the pair with product 1 is real there (no oscillation is born).
    codim2 : list of Codim2Point
    success : bool
    message : str
        Why each end stopped.
    critical, angle : (m,) arrays or None
        Stability boundaries of a controlled loop (kind ``"stability-boundary"``,
        :mod:`ridechaos.control.boundary`): the critical multiplier's kind ("flip", "neimark-sacker", "fold")
        and its argument theta [rad] at each point; None for the curves of this module.
    """

    kind: str
    keys: tuple
    k: int
    p: np.ndarray
    x: np.ndarray
    multipliers: np.ndarray
    neutral_saddle: np.ndarray
    codim2: list = field(default_factory=list)
    success: bool = True
    message: str = "completed"
    critical: np.ndarray | None = None
    angle: np.ndarray | None = None

    def summary(self) -> dict:
        extra = {} if self.critical is None else {"critical": sorted(set(self.critical.tolist()))}
        return {**extra, "kind": self.kind, "keys": list(self.keys), "k": self.k, "points": int(self.p.shape[0]),
                "range": {key: [float(self.p[:, i].min()), float(self.p[:, i].max())] if self.p.size else []
                          for i, key in enumerate(self.keys)},
                "codim2": [c.as_dict(self.keys) for c in self.codim2], "success": self.success,
                "message": self.message}


class _CurveProblem:
    """The extended system of the module docstring for one map, period k and curve kind."""

    def __init__(self, pmap, k: int, kind: str, scale: np.ndarray):
        self.pmap = pmap
        self.k = int(k)
        self.kind = kind
        self.scale = np.asarray(scale, dtype=float)  # S: the unknowns' scales
        self.b = None
        self.c = None

    def _it(self, x, p, jac):
        return self.pmap.iterate(x, np.asarray(p, dtype=float), self.k, jac)

    def set_borders(self, v, w):
        self.c = v / np.linalg.norm(v)
        self.b = w / np.linalg.norm(w)

    def init_borders(self, M):
        """Borders from the singular vectors of A(M) for its smallest singular value."""
        U, _, Vt = np.linalg.svd(_test_matrix(self.kind, M))
        self.set_borders(Vt[-1], U[:, -1])

    def _g(self, M):
        r = _bordered(_test_matrix(self.kind, M), self.b, self.c)
        return None if r is None else r[2]

    def evaluate(self, z):
        """H(z) (n + 1,), its Jacobian (n + 1, n + 2) and the point's data, or None where the map fails."""
        n = z.size - 2
        x, p = z[:n], z[n:]
        r = self._it(x, p, True)
        if r is None:
            return None
        P, M = r
        A = _test_matrix(self.kind, M)
        bs = _bordered(A, self.b, self.c)
        if bs is None:
            return None
        v, w, g = bs
        J = np.zeros((n + 1, n + 2))
        J[:n, :n] = M - np.eye(n)
        dps = EPS_P * np.maximum(1.0, np.abs(p))
        Mp = []
        for i in range(2):
            e = np.zeros(2)
            e[i] = dps[i]
            rp, rm = self._it(x, p + e, True), self._it(x, p - e, True)
            if rp is None or rm is None:
                return None
            J[:n, n + i] = (rp[0] - rm[0]) / (2 * dps[i])
            Mp.append((rp[1] - rm[1]) / (2 * dps[i]))
        data = {"P": P, "M": M, "v": v, "w": w, "g": g}
        if self.kind == "neimark-sacker":
            for j in range(n + 2):
                if j < n:
                    dx = EPS_X * max(1.0, abs(x[j]))
                    e = np.zeros(n)
                    e[j] = dx
                    rp, rm = self._it(x + e, p, True), self._it(x - e, p, True)
                    if rp is None or rm is None:
                        return None
                    gp, gm = self._g(rp[1]), self._g(rm[1])
                    step = dx
                else:
                    i = j - n
                    gp, gm = self._g(M + Mp[i] * dps[i]), self._g(M - Mp[i] * dps[i])
                    step = dps[i]
                if gp is None or gm is None:
                    return None
                J[n, j] = (gp - gm) / (2 * step)
        else:
            nv = np.linalg.norm(v)
            vh = v / nv
            ex = EPS_X * max(1.0, float(np.max(np.abs(x))))
            rp, rm = self._it(x + ex * vh, p, True), self._it(x - ex * vh, p, True)
            if rp is None or rm is None:
                return None
            Bv = (rp[1] - rm[1]) / (2 * ex)  # D^2 P[vh, .]
            J[n, :n] = -nv * (w @ Bv)
            for i in range(2):
                J[n, n + i] = -(w @ (Mp[i] @ v))
            data["Bv"] = Bv
            data["vh"] = vh
            data["ex"] = ex
        H = np.append(P - x, g)
        return H, J, data

    def correct(self, z_pred, tau, tol):
        """Newton on H = 0, tau . (z - z_pred) / S = 0 (scaled); (z, J, data, iterations) or None."""
        S = self.scale
        z = z_pred.copy()
        for it in range(MAX_CORRECTOR):
            ev = self.evaluate(z)
            if ev is None:
                return None
            H, J, data = ev
            if np.max(np.abs(H)) <= tol:
                return z, J, data, it
            A = np.vstack([J * S, tau])
            rhs = -np.append(H, tau @ ((z - z_pred) / S))
            try:
                dz = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(dz)):
                return None
            z = z + S * dz
        return None

    def tangent(self, J, prev):
        """Unit null vector of J S (scaled coordinates; the last right singular vector), oriented along
        ``prev``; None where J S has not full rank (a branch point of the curve)."""
        JS = J * self.scale
        _, sv, Vt = np.linalg.svd(JS)
        if sv[-1] <= 1e-13 * max(sv[0], 1e-300):
            return None
        t = Vt[-1]
        d = t @ prev
        if d == 0.0:
            return t
        return t if d > 0 else -t

    def tests(self, z, data, orient):
        """The codimension-2 test functions at a corrected point: {name: value}; ``orient`` (v, w) of the
        previous point keeps the null vectors' signs continuous."""
        M = data["M"]
        n = M.shape[0]
        mu = _eig(M)
        if self.kind == "neimark-sacker":
            kap = _resonance_kappa(mu)
            return {"1:1 resonance": kap - 1.0, "1:2 resonance": kap + 1.0, "1:3 resonance": kap + 0.5,
                    "1:4 resonance": kap}, None
        v = data["v"] / np.linalg.norm(data["v"])
        w = data["w"] / np.linalg.norm(data["w"])
        if orient is not None:
            v = v if v @ orient[0] >= 0 else -v
            w = w if w @ orient[1] >= 0 else -w
        wv = float(w @ v)
        Bvv = data["Bv"] @ data["vh"]  # B(v, v): quadratic in v, the same for either sign
        vh_sign = 1.0 if data["vh"] @ v >= 0 else -1.0
        out = {}
        if self.kind == "fold":
            out["cusp"] = float(w @ Bvv) / 2.0
            out["fold-flip"] = float(np.linalg.det(M + np.eye(n)))
            out["1:1 resonance"] = wv
        else:
            out["fold-flip"] = float(np.linalg.det(M - np.eye(n)))
            out["1:2 resonance"] = wv
            c = self._cubic(z, data, v, w, Bvv, vh_sign)
            if c is not None:
                out["generalised period doubling"] = c
        return out, (v, w)

    def _cubic(self, z, data, v, w, Bvv, vh_sign):
        """The doubling's normal-form coefficient c (module docstring), or None."""
        n = z.size - 2
        x, p = z[:n], z[n:]
        e = EPS_C * max(1.0, float(np.max(np.abs(x))))
        C = []
        big = 0.0
        for h in (e, 2 * e, 4 * e):  # D^3 P[v, v, v] by central differences at three steps
            pts = []
            for s in (2.0, 1.0, -1.0, -2.0):
                r = self._it(x + s * h * v, p, False)
                if r is None:
                    return None
                pts.append(r[0])
                big = max(big, float(np.max(np.abs(r[0]))))
            C.append((pts[0] - 2 * pts[1] + 2 * pts[2] - pts[3]) / (2 * h**3))
        # a smooth map's quotients are C + K h^2 + O(h^4): their successive differences grow 4-fold with h.
        # Where they do not (above the rounding floor), the map is not smooth here (a tire lifting off, a stop
        # engaging: then they shrink like 1/h) and the coefficient is not computed.
        d1, d2 = np.linalg.norm(C[1] - C[0]), np.linalg.norm(C[2] - C[1])
        floor = 1e3 * 2.2e-16 * max(1.0, big) / e**3
        if max(d1, d2) > floor and not (d1 > 0 and 2.0 <= d2 / d1 <= 8.0):
            return None
        C = (4 * C[0] - C[1]) / 3  # Richardson: O(e^4)
        M = data["M"]
        try:
            h2 = np.linalg.solve(np.eye(n) - M, Bvv)
        except np.linalg.LinAlgError:
            return None
        Bvh = vh_sign * (data["Bv"] @ h2)  # B(v, h2), v = vh_sign * vh
        # c (w^T v): the same zeros as c away from the 1:2 resonance, where w^T v -> 0 and c has a pole
        return float(w @ (C + 3 * Bvh)) / 6


def _refine(prob, kind, name, z0, tau0, ds, orient, tol):
    """Secant (Illinois) in arclength s in (0, ds) for the zero of test ``name`` on the corrected curve."""

    def phi(s):
        c = prob.correct(z0 + s * prob.scale * tau0, tau0, tol)
        if c is None:
            return None
        z, J, data, _ = c
        t, _ = prob.tests(z, data, orient)
        return (t.get(name), z) if t.get(name) is not None else None

    return secant_zero(phi, ds, REFINE_RTOL, MAX_REFINE)


def _one_way(prob, z, tau, data, *, box, ds, ds_min, ds_max, max_points, tol, start):
    """Points from the corrected point z along tau until the box, the point budget, ds_min or the curve closes;
    returns (zs, datas, taus, dss, message)."""
    zs, datas, taus, dss = [z], [data], [tau], []
    S = prob.scale
    n = z.size - 2
    message = f"{max_points} points"
    while len(zs) < max_points:
        c = prob.correct(z + ds * S * tau, tau, tol)
        if c is None:
            ds *= 0.5
            if ds < ds_min:
                message = f"step below ds_min = {ds_min:g}"
                break
            continue
        zc, J, dat, it = c
        t = prob.tangent(J, tau)
        if t is None:
            message = "the extended system is singular"
            break
        dss.append(ds)
        prob.set_borders(dat["v"], dat["w"])
        z, tau = zc, t
        zs.append(z)
        datas.append(dat)
        taus.append(tau)
        if it <= EASY_ITERATIONS:
            ds = min(ds * GROW, ds_max)
        p = z[n:]
        if not (box[0][0] <= p[0] <= box[0][1] and box[1][0] <= p[1] <= box[1][1]):
            message = "left the parameter box"
            break
        if len(zs) > 4 and _segment_distance(start, zs[-2], z, S) < ds:
            message = "the curve closed"
            break
    return zs, datas, taus, dss, message


def _segment_distance(q, a, b, S) -> float:
    """Scaled distance of the point q to the segment [a, b]."""
    q, a, b = q / S, a / S, b / S
    d = b - a
    t = float(np.clip((q - a) @ d / max(d @ d, 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(q - a - t * d))


def continue_curve(build, x0, p0, *, kind: str, k: int = 1, keys=("p1", "p2"), steps_per_period: int | None = None,
                   box=None, scale=None, ds: float = 0.01, ds_min: float = 1e-6, ds_max: float = 0.05,
                   max_points: int = 400, tol: float = 1e-10, both: bool = True, refine: bool = True,
                   fix: int = 1) -> Curve:
    """Continue the curve of ``kind`` ("fold", "period-doubling", "neimark-sacker"; or "fold", "pd", "ns") of
    period-k orbits through the point x0 near the bifurcation at parameters p0 = (p_1, p_2).

    ``build`` is a ``FlowMap`` or ``DiscreteMap`` whose parameter is the 2-vector p (or ``build(p) ->
    (system, T)``, with ``steps_per_period``).  The start is corrected onto the curve with p[``fix``] held;
    the curve is then followed in both directions (``both``) inside ``box`` = ((lo_1, hi_1), (lo_2, hi_2))
    (default unbounded), with arclength step ``ds`` in coordinates scaled by ``scale`` (n + 2,) (default: 1
    for the states, the box's widths or max(1, |p0|) for the parameters), for at most ``max_points`` points
    each way.  Codimension-2 points are detected and, unless ``refine=False``, refined.
    """
    kind = CURVE_KINDS.get(kind, kind)
    if kind not in CURVE_KINDS.values():
        raise ConfigError(f"--kind: {kind!r} is not one of fold, pd, ns")
    if k < 1:
        raise ConfigError(f"--k: must be >= 1, got {k!r}")
    if fix not in (0, 1):
        raise ConfigError(f"fix: the parameter held at the start is 0 or 1, got {fix!r}")
    pmap = _as_map(build, steps_per_period)
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    p0 = np.asarray(p0, dtype=float)
    n = x0.size
    if kind == "neimark-sacker" and n < 2:
        raise ConfigError("--kind ns: a Neimark-Sacker point needs at least two states")
    if box is None:
        box = ((-math.inf, math.inf), (-math.inf, math.inf))
    if scale is None:
        ps = [hi - lo if math.isfinite(hi - lo) and hi > lo else max(1.0, abs(p0[i])) for i, (lo, hi) in
              enumerate(box)]
        scale = np.concatenate([np.ones(n), ps])
    prob = _CurveProblem(pmap, k, kind, scale)
    empty = Curve(kind, tuple(keys), k, np.empty((0, 2)), np.empty((0, n)), np.empty((0, n), complex),
                  np.empty(0, bool), [], False, "")
    r = pmap.iterate(x0, p0, k, True)
    if r is None:
        empty.message = "the map cannot be evaluated at the start"
        return empty
    prob.init_borders(r[1])
    # the start: Newton with p[fix] held (the tangent row replaced by e_fix)
    z = np.append(x0, p0)
    e = np.zeros(n + 2)
    e[n + fix] = 1.0
    c = prob.correct(z, e, tol)
    if c is None:  # once more, with borders from the singular vectors where the first attempt started
        prob.init_borders(r[1])
        c = prob.correct(z, e, tol * 10)
    if c is None:
        empty.message = "no bifurcation point at the start: the corrector did not converge"
        return empty
    z, J, data, _ = c
    prob.set_borders(data["v"], data["w"])
    ev = prob.evaluate(z)
    if ev is None:
        empty.message = "the map cannot be evaluated at the start"
        return empty
    _, J, data = ev
    guess = np.zeros(n + 2)
    guess[n + 1 - fix] = 1.0  # forward: the free parameter increasing (else the held one)
    tau = prob.tangent(J, guess)
    if tau is not None and tau @ guess == 0.0 and tau[n + fix] < 0:
        tau = -tau
    if tau is None:
        empty.message = "the extended system is singular at the start"
        return empty
    b0, c0 = prob.b.copy(), prob.c.copy()
    kw = dict(box=box, ds=ds, ds_min=ds_min, ds_max=ds_max, max_points=max_points, tol=tol, start=z)
    fwd = _one_way(prob, z, tau, data, **kw)
    messages = [f"forward: {fwd[4]}"]
    zs, datas, taus, dss = fwd[0], fwd[1], fwd[2], fwd[3]
    if both and not fwd[4].startswith("the curve closed"):  # a closed curve is whole already
        prob.b, prob.c = b0, c0
        bwd = _one_way(prob, z, -tau, data, **kw)
        messages.append(f"backward: {bwd[4]}")
        zs = bwd[0][:0:-1] + zs
        datas = bwd[1][:0:-1] + datas
        taus = [-t for t in bwd[2][:0:-1]] + taus
        dss = bwd[3][::-1] + dss
    Z = np.array(zs)
    mu = np.array([_eig(d["M"]) for d in datas])
    neutral = np.zeros(len(zs), bool)
    if kind == "neimark-sacker":
        for i, m in enumerate(mu):
            kap = _resonance_kappa(m)
            neutral[i] = abs(kap) > 1.0
    codim2 = _codim2(prob, Z, datas, taus, dss, tol, refine)
    return Curve(kind, tuple(keys), k, Z[:, n:], Z[:, :n], mu, neutral, codim2, True, "; ".join(messages))


def _codim2(prob, Z, datas, taus, dss, tol, refine):
    out = []
    orient = None
    tests, orients = [], []
    for z, d in zip(Z, datas):
        prob.set_borders(d["v"], d["w"])
        t, orient = prob.tests(z, d, orient)
        tests.append(t)
        orients.append(orient)
    n = Z.shape[1] - 2

    def sign(j, name):
        v = tests[j].get(name) if 0 <= j < len(tests) else None
        return 0.0 if v is None else math.copysign(1.0, v)

    for i in range(len(tests) - 1):
        for name, a in tests[i].items():
            b = tests[i + 1].get(name)
            if b is None or not (a * b < 0):
                continue
            # a persistent change only: the sign before (after) it as at i (i + 1), where those points exist;
            # a test that flips back and forth is noise (e.g. a map that is only piecewise smooth)
            if sign(i - 1, name) == -sign(i, name) or sign(i + 2, name) == -sign(i + 1, name):
                continue
            w = a / (a - b)
            z = Z[i] + w * (Z[i + 1] - Z[i])
            refined = False
            if refine:
                prob.set_borders(datas[i]["v"], datas[i]["w"])
                zr = _refine(prob, prob.kind, name, Z[i], taus[i], dss[i], orients[i], tol)
                if zr is not None:
                    z, refined = zr, True
            out.append(Codim2Point(name, z[n:].copy(), z[:n].copy(), i, refined))
    return out


def check_keys2(keys) -> None:
    """Two different real configuration keys (--x, --y); ConfigError otherwise."""
    kinds = {k.dotted: k.kind for k in SCHEMA}
    for key in keys:
        if kinds.get(key) is not float:
            raise ConfigError(f"--x/--y: {key!r} is not a numeric (real) configuration key")
    if keys[0] == keys[1]:
        raise ConfigError("--x/--y: give two different keys")


def car_builder2(config: Config, keys, model: str = "halfcar") -> callable:
    """``build(p) -> (system, period)`` for the half car (or the full car, ``model = "fullcar"``) with
    ``keys[0] = p[0]``, ``keys[1] = p[1]`` (:func:`ridechaos.analysis.continuation.model_builder`)."""
    from ..roads import make_road
    from .continuation import model_builder

    check_keys2(keys)
    if make_road(config).period is None:
        raise ConfigError(f"road.kind: curves need a periodic road, got {config.road.kind!r}")
    return model_builder(config, keys, model)


@dataclass
class CurvesStudy:
    """What ``ridechaos curves`` computes: the curves started from the codimension-1 points of a 1-parameter
    branch (``starts``: kind, p, x of each)."""

    keys: tuple
    curves: list
    starts: list

    @property
    def success(self) -> bool:
        """At least one curve was traced (a start that failed is reported in its curve's message)."""
        return any(c.success for c in self.curves)

    def summary(self) -> dict:
        return {"keys": list(self.keys), "curves": [c.summary() for c in self.curves],
                "codim2": [dict(c2.as_dict(self.keys), curve=i) for i, c in enumerate(self.curves)
                           for c2 in c.codim2],
                "starts": [{"kind": s["kind"], self.keys[0]: s["p"][0], self.keys[1]: s["p"][1],
                            "curve": s.get("curve")} for s in self.starts],
                "success": self.success}

    def to_dataset(self):
        """One dataset: the points of every curve along ``point`` (with their ``curve`` index), the
        codimension-2 points along ``codim2``."""
        import xarray as xr

        cs = self.curves
        n = max((c.x.shape[1] for c in cs), default=0)
        idx = np.concatenate([np.full(c.p.shape[0], i) for i, c in enumerate(cs)]) if cs else np.empty(0, int)
        P = np.concatenate([c.p for c in cs]) if cs else np.empty((0, 2))
        X = np.concatenate([c.x for c in cs]) if cs else np.empty((0, n))
        MU = np.concatenate([c.multipliers for c in cs]) if cs else np.empty((0, n), complex)
        NS = np.concatenate([c.neutral_saddle for c in cs]) if cs else np.empty(0, bool)
        c2 = [(i, q) for i, c in enumerate(cs) for q in c.codim2]
        ds = xr.Dataset(
            {"curve": ("point", idx.astype(np.int32)),
             "x_param": ("point", P[:, 0], {"long_name": self.keys[0]}),
             "y_param": ("point", P[:, 1], {"long_name": self.keys[1]}),
             "x0": (("point", "state"), X),
             "multiplier_real": (("point", "index"), MU.real),
             "multiplier_imag": (("point", "index"), MU.imag),
             "neutral_saddle": ("point", NS.astype(np.int8)),
             "curve_kind": ("curve_index", np.array([c.kind for c in cs], dtype=str)),
             "curve_k": ("curve_index", np.array([c.k for c in cs], dtype=np.int32)),
             "curve_message": ("curve_index", np.array([c.message for c in cs], dtype=str)),
             "codim2_kind": ("codim2", np.array([q.kind for _, q in c2], dtype=str)),
             "codim2_curve": ("codim2", np.array([i for i, _ in c2], dtype=np.int32)),
             "codim2_x_param": ("codim2", np.array([q.p[0] for _, q in c2], dtype=float)),
             "codim2_y_param": ("codim2", np.array([q.p[1] for _, q in c2], dtype=float)),
             "codim2_refined": ("codim2", np.array([q.refined for _, q in c2], dtype=np.int8))},
            attrs={"x_key": self.keys[0], "y_key": self.keys[1], "success": int(self.success)})
        if any(c.critical is not None for c in cs):  # stability boundaries of a controlled loop
            ds["critical_kind"] = ("point", np.concatenate([
                c.critical if c.critical is not None else np.full(c.p.shape[0], "") for c in cs]).astype(str))
            ds["critical_angle"] = ("point", np.concatenate([
                c.angle if c.angle is not None else np.full(c.p.shape[0], np.nan) for c in cs]),
                {"units": "rad", "long_name": "argument of the critical multiplier"})
        return ds


def curves_study(config: Config, *, x: str = "road.frequency", y: str = "road.amplitude",
                 x_range=None, y_range=None, start: float | None = None, stop: float | None = None,
                 kinds=("fold", "pd", "ns"), k: int = 1, from_branch=None, max_points: int = 200,
                 ds: float = 0.01, ds_max: float = 0.05, tol: float = 1e-9, model: str = "halfcar") -> CurvesStudy:
    """The car's (``model``'s: "halfcar" or "fullcar") codimension-1 curves in (``x``, ``y``).

    Starts: the bifurcations of ``from_branch`` (a :class:`~ridechaos.analysis.continuation.Branch` in ``x``
    at the configuration's ``y``), or of a branch continued here in ``x`` from ``start`` to ``stop`` (default
    the sweep range) at the configuration's ``y``; those of ``kinds`` start a curve each.  The curves stay in
    ``x_range`` x ``y_range`` (default: [start, stop] and [0.5, 1.5] times the configuration's ``y``).
    """
    from .continuation import check_model, continue_orbits

    keys = (x, y)
    build = car_builder2(config, keys, model)
    y0 = float(config[y])
    want = {CURVE_KINDS.get(kd.strip(), kd.strip()) for kd in kinds}
    bad = want - set(CURVE_KINDS.values())
    if bad:
        raise ConfigError(f"--kind: {sorted(bad)[0]!r} is not one of fold, pd, ns")
    if from_branch is None:
        from_branch = continue_orbits(config, param=x, start=start, stop=stop, k=k, model=model)
    elif from_branch.k != k:
        raise ConfigError(f"--k: the branch of --from has period {from_branch.k}, not {k}")
    elif from_branch.x.shape[1] != check_model(model):
        raise ConfigError(f"--from: the branch has {from_branch.x.shape[1]} states, the {model} "
                          f"{check_model(model)}: continue it with the same --model")
    lo = float(np.min(from_branch.p)) if from_branch.p.size else (config.sweep.fmin if start is None else start)
    hi = float(np.max(from_branch.p)) if from_branch.p.size else (config.sweep.fmax if stop is None else stop)
    xr_ = tuple(x_range) if x_range is not None else (lo, hi)
    yr_ = tuple(y_range) if y_range is not None else tuple(sorted((0.5 * y0, 1.5 * y0)))
    for name, (a, b) in (("--x-range", xr_), ("--y-range", yr_)):
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ConfigError(f"{name}: needs two finite values lo < hi, got {a!r} {b!r}")
    pmap = FlowMap(build, config.solver.steps_per_period)
    starts, curves = [], []
    kk = from_branch.k
    for bif in from_branch.bifurcations:
        if bif.kind not in want:
            continue
        xb = bif.x if bif.x is not None else from_branch.x[bif.index]
        start = {"kind": bif.kind, "p": [float(bif.p), y0], "curve": None}
        starts.append(start)
        # a start on a curve already traced (a curve through two points of the branch) is not traced again
        z = np.concatenate([xb, [bif.p, y0]])
        S = np.concatenate([np.ones(xb.size), [xr_[1] - xr_[0], yr_[1] - yr_[0]]])
        for i, c in enumerate(curves):
            if c.kind == bif.kind and c.p.shape[0] and np.min(np.linalg.norm(
                    (np.hstack([c.x, c.p]) - z) / S, axis=1)) < 2 * ds_max:
                start["curve"] = i
                break
        if start["curve"] is None:
            start["curve"] = len(curves)
            curves.append(continue_curve(pmap, xb, (bif.p, y0), kind=bif.kind, k=kk, keys=keys, box=(xr_, yr_),
                                         max_points=max_points, ds=ds, ds_max=ds_max, tol=tol))
    return CurvesStudy(keys, curves, starts)


def branch_from_dataset(ds, param: str):
    """The :class:`~ridechaos.analysis.continuation.Branch` of a ``ridechaos continue --out`` file (its
    bifurcations with their states; a file without ``bifurcation_x0`` starts each from the branch point
    nearest in the parameter).  Raises ConfigError if it continued another key than ``param``."""
    from .continuation import Bifurcation, Branch

    for v in ("param_value", "x0", "bifurcation_p", "bifurcation_kind"):
        if v not in ds:
            raise ConfigError(f"--from: not a `ridechaos continue` output (no {v!r})")
    if ds.attrs.get("param") != param:
        raise ConfigError(f"--from: the branch continued {ds.attrs.get('param')!r}, not --x {param!r}")
    p = ds["param_value"].values
    x = ds["x0"].values
    bifs = []
    for j, (bp, kind) in enumerate(zip(ds["bifurcation_p"].values, ds["bifurcation_kind"].values)):
        if "bifurcation_x0" in ds:
            xb, idx = ds["bifurcation_x0"].values[j], int(ds["bifurcation_index"].values[j])
        else:
            idx = int(np.argmin(np.abs(p - bp)))
            xb = x[idx]
        bifs.append(Bifurcation(str(kind), float(bp), idx, np.array(xb, dtype=float), "bifurcation_x0" in ds))
    n = x.shape[1]
    return Branch(param, int(ds.attrs.get("k", 1)), p, x, np.zeros((p.size, n), complex), np.zeros(p.size, bool),
                  np.full(p.size, np.nan), bifs)

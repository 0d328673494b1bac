"""Floquet multipliers of a controlled periodic orbit: the discretised monodromy of the delay equation.

With RK4 steps h and a delay tau = N h, the state of the discretised delay loop at t_k is the history
segment it reads: the N + 1 stored points j = k - N .. k, each with the state y_j, the derivative d_j
(the Hermite data) and the auxiliary outputs a_j the law reads back (:mod:`ridechaos.control.history`).
One forcing period T = tau maps that segment to the next,

    z_(k+N) = Phi(z_k),   z = (y_j, d_j, a_j)_(j = k-N..k),

and a T-periodic orbit of the loop is a fixed point z* of Phi.  Its multipliers are the eigenvalues of
the monodromy M = dPhi/dz at z* (dimension (N + 1)(2 n + n_aux)); the largest few come from ARPACK's
implicitly restarted Arnoldi iteration (scipy.sparse.linalg.eigs) with M v by central differences,
M v ~ (Phi(z* + e v) - Phi(z* - e v)) / (2 e): each product is two runs of one period.  The orbit is
stable when all multipliers lie inside the unit circle.  Without delay dependence (passive, skyhook,
lqr, sliding) the nonzero multipliers are the ordinary Floquet multipliers of the ODE orbit
(tests/test_floquet.py), the others vanish.

D. Breda, S. Maset, R. Vermiglio, Stability of Linear Delay Differential Equations, Springer (2015),
ch. 3-4 (discretised monodromy operators); K. Engelborghs, T. Luzyanina, D. Roose, ACM TOMS 28 (2002) 1
(DDE-BIFTOOL: the same construction for periodic orbits of delay equations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..integrate.observers import Recorder
from ..integrate.rk import integrate_fixed
from ..integrate.tableau import RK4
from .common import N_CL_OUTPUTS
from .history import M_COUNT, M_NBUF, delay_observer, history_start

__all__ = ["DelayFloquet", "segment_multipliers", "controlled_floquet", "pyragas_gain_map", "pyragas_delay_map"]


@dataclass
class DelayFloquet:
    """Leading Floquet multipliers of a controlled orbit (largest modulus first)."""

    multipliers: np.ndarray
    residual: float
    dimension: int
    products: int
    controller: str = ""

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        return self.max_abs < 1.0

    def summary(self) -> dict:
        return {"controller": self.controller, "max_abs_multiplier": self.max_abs, "stable": self.stable,
                "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
                "fixed_point_residual": self.residual, "dimension": self.dimension, "products": self.products}


def segment_multipliers(system: tuple, H: tuple, y: np.ndarray, t0: float, h: float, N: int, *, k: int = 8,
                        eps: float = 1e-6, n_outputs: int = N_CL_OUTPUTS, inert_tail: int = 0,
                        n_seg: int | None = None) -> DelayFloquet:
    """Leading k multipliers of the period map Phi of N RK4 steps from t0 for the loop (system, H) whose
    history holds the segment ending at (t0, y) (module docstring).  H and y are left as they were.
    ``inert_tail``: trailing states that never change (left out: each would add a multiplier 1).  ``n_seg``: the
    segment's steps, ceil(tau / h) (default N: tau = the period)."""
    from scipy.sparse.linalg import LinearOperator, eigs

    tb, yb, db, meta, ab = H.t, H.y, H.dy, H.meta, H.aux
    count = int(meta[M_COUNT])
    nbuf = int(meta[M_NBUF])
    Ns = N if n_seg is None else int(n_seg)
    if count < Ns + 1 or Ns + 1 > nbuf:
        raise ValueError("the history does not hold a whole delay segment")
    n, na = yb.shape[1], ab.shape[1]
    idx0 = (np.arange(count - Ns - 1, count)) % nbuf
    base = [a.copy() for a in (tb, yb, db, meta, ab)]
    w0 = system.w.copy() if hasattr(system, "w") else None  # a closed loop's scratch (LoopSystem)

    live = np.arange(n - int(inert_tail))
    nl = live.size

    def pack(idx):
        return np.concatenate([yb[idx][:, live].ravel(), db[idx][:, live].ravel(), ab[idx].ravel()])

    z0 = pack(idx0)
    scale = np.maximum(np.abs(z0), 1e-3 * (np.max(np.abs(z0)) + 1e-300))
    m1, m2 = (Ns + 1) * nl, 2 * (Ns + 1) * nl

    def restore():
        for a, b in zip((tb, yb, db, meta, ab), base):
            a[...] = b
        if w0 is not None:
            system.w[:] = w0

    def phi(z):
        restore()
        yb[np.ix_(idx0, live)] = z[:m1].reshape(Ns + 1, nl)
        db[np.ix_(idx0, live)] = z[m1:m2].reshape(Ns + 1, nl)
        if na:
            ab[idx0] = z[m2:].reshape(Ns + 1, na)
        yy = yb[idx0[-1]].copy()
        obs = delay_observer(H, Recorder(n_states=n).state, n_outputs)
        st = integrate_fixed(system, obs, RK4, yy, t0, h, N)
        if not st.success:
            raise FloatingPointError(f"the period map failed ({st.message})")
        c = int(meta[M_COUNT])
        return pack(np.arange(c - Ns - 1, c) % nbuf)

    calls = [0]

    def matvec(v):
        v = np.asarray(v, dtype=float).ravel()
        calls[0] += 1
        e = eps / max(np.linalg.norm(v / scale, np.inf), 1e-300)
        return (phi(z0 + e * v) - phi(z0 - e * v)) / (2 * e)

    try:
        resid = float(np.max(np.abs(phi(z0) - z0) / scale))
        dim = z0.size
        # scaled operator D^-1 M D (same spectrum, better conditioned for Arnoldi)
        op = LinearOperator((dim, dim), matvec=lambda v: matvec(scale * np.ravel(v)) / scale, dtype=float)
        vals = eigs(op, k=min(k, dim - 2), which="LM", return_eigenvectors=False, tol=1e-10, maxiter=2000,
                    v0=np.ones(dim))
    finally:
        restore()
    vals = vals[np.argsort(-np.abs(vals))]
    return DelayFloquet(vals, resid, dim, calls[0])


def controlled_floquet(config: Config, controller: str | None = None, *, k: int = 8) -> DelayFloquet:
    """Run the loop (``control.on_periods`` off, ``control.periods`` on) to its orbit and return the leading
    multipliers of its forcing-period map there (any tau: the segment is the last ceil(tau / h) steps).
    Needs the fixed-step solver and a periodic road."""
    from .closedloop import closed_loop

    if config.solver.method != "rk4":
        raise ConfigError("solver.method: the discretised monodromy needs the fixed-step rk4 solver")
    loop = closed_loop(config, controller)
    if loop.model.road.period is None:
        raise ConfigError("road.kind: Floquet multipliers need a periodic road")
    h, T, n = loop.h, loop.T, loop.n
    N = round(T / h)
    n_seg = int(math.ceil(loop.tau / h - 1e-9))
    c = config.control
    y = np.zeros(n)
    history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
    obs = delay_observer(loop.H, Recorder(n_states=n).state, N_CL_OUTPUTS)
    st = integrate_fixed(loop.system, obs, RK4, y, 0.0, h, c.on_periods * N)
    t = c.on_periods * N * h
    loop.switch_on(t, y)
    if st.success:
        st = integrate_fixed(loop.system, obs, RK4, y, t, h, c.periods * N)
    if not st.success:
        raise FloatingPointError(f"the controlled run failed ({st.message})")
    res = segment_multipliers(loop.system, loop.H, y, t + c.periods * N * h, h, N, k=k,
                              n_seg=n_seg)
    res.controller = loop.controller
    return res


def upo_segment_loop(config: Config, x0: np.ndarray, controller: str = "pyragas"):
    """A loop whose history is the passive orbit through x0 (phase 0) over one period, ready at t = T with
    the controller on: for Pyragas (tau = T) the force vanishes on that orbit, so it is a fixed point of the
    loop's period map; for the passive loop it is the ODE orbit itself."""
    from .closedloop import closed_loop

    loop = closed_loop(config, controller)
    h, N = loop.h, round(loop.T / loop.h)
    y = np.zeros(loop.n)
    y[:8] = x0
    # before the segment the history is its first point: where N h falls an ulp short of tau, the first stage
    # of the controlled period reads just before t = 0, and must read the orbit there, not a constant 0
    loop.H.hconst[:] = y
    history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
    obs = delay_observer(loop.H, Recorder(n_states=loop.n).state, N_CL_OUTPUTS)
    integrate_fixed(loop.system, obs, RK4, y, 0.0, h, N)  # controller off: the passive flow
    loop.cp[0] = 1.0
    return loop, y, N * h, N


def pyragas_gain_map(config: Config, x0: np.ndarray, kv_heave: np.ndarray, kv_pitch: np.ndarray, *,
                     k: int = 4, progress=None) -> np.ndarray:
    """max |multiplier| of the Pyragas loop (tau = T, body velocity gains) on the orbit through x0 for every
    (kv_heave [N s/m], kv_pitch [N m s/rad]) pair: shape (len(kv_heave), len(kv_pitch)); < 1 where the
    control stabilises the orbit.  The orbit is the same for every gain (the control is non-invasive)."""
    from .pyragas import CP_K, gain_matrix

    out = np.full((len(kv_heave), len(kv_pitch)), math.nan)
    loop, y, t0, N = upo_segment_loop(config, x0)
    total = out.size
    for i, a in enumerate(kv_heave):
        for j, b in enumerate(kv_pitch):
            K = gain_matrix(config.replace({"control.pyragas_kv_heave": float(a), "control.pyragas_kv_pitch": float(b),
                                            "control.pyragas_kx_heave": 0.0, "control.pyragas_kx_pitch": 0.0}))
            loop.cp[CP_K:CP_K + 8] = K.ravel()
            try:
                out[i, j] = segment_multipliers(loop.system, loop.H, y, t0, loop.h, N, k=k).max_abs
            except (FloatingPointError, ArithmeticError):
                pass
            if progress is not None:
                progress(i * len(kv_pitch) + j + 1, total)
    return out


def pyragas_delay_map(config: Config, kv_pitch: np.ndarray, tau: np.ndarray, *, k: int = 4,
                      progress=None) -> tuple[np.ndarray, np.ndarray]:
    """(max |multiplier|, fixed-point residual) of the Pyragas loop's own periodic orbit for every
    (kv_pitch [N m s/rad], tau [s]) pair, each of shape (len(kv_pitch), len(tau)).  Each point first runs the
    loop for ``control.periods`` (for tau != T the orbit is not the UPO and the control is invasive); a large
    residual means it had not settled on a T-periodic orbit (chaotic, or slow), so its multipliers describe
    no orbit.  NaN where the run failed."""
    out = np.full((len(kv_pitch), len(tau)), math.nan)
    res = np.full_like(out, math.nan)
    total = out.size
    for i, g in enumerate(kv_pitch):
        for j, d in enumerate(tau):
            cfg = config.replace({"control.pyragas_kv_pitch": float(g), "control.tau": float(d)})
            try:
                r = controlled_floquet(cfg, "pyragas", k=k)
                out[i, j], res[i, j] = r.max_abs, r.residual
            except (FloatingPointError, ArithmeticError, ValueError, ConfigError):
                pass
            if progress is not None:
                progress(i * len(tau) + j + 1, total)
    return out, res

"""``sliding``: plain sliding-mode tracking of a target periodic orbit with a boundary layer (Slotine &
Li, Applied Nonlinear Control, Prentice Hall 1991, ch. 7), the chattering-free SMC the source paper
compares with in its refs. [19], [20].

The target is the car's own period-1 orbit at the forcing frequency: the unstable one inside the
chaotic attractor when there is one (:func:`ridechaos.analysis.orbits.find_upos`), else the stable
orbit.  It is tabulated on half an RK4 step over one period, q_r = (x_b, theta), q_r' and q_r'',
and read at t mod T (cubic Hermite for q_r and q_r', linear for q_r'').  Per channel c:

    e = q - q_r,   S = e' + lambda e,
    a_c = q_r'' - f^_c(t, y) - lambda e' - K sat(S / phi),

with f^ the nominal passive body accelerations; (a_heave, a_pitch) are inverted to (u_f, u_r) through
the nominal actuator map (``common.forces_for``).  Outside the layer |S| <= phi, S' = -K sign(S) (up to
the model error) reaches it in finite time; inside, the error decays as e' = -lambda e to O(phi / K).
Unlike the delayed-feedback laws, it needs the target orbit: a model-based computation before the run.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._jit import njit
from .common import C_ACTIVE, C_OWN, W_AUX, W_T1, W_U, forces_for, nominal_accel

__all__ = ["target_orbit"]

CONTROLLER = {
    "name": "sliding", "order": 60, "doc": "sliding-mode tracking of a tabulated UPO (no delay)",
    "fullcar": False, "compile_s": 17,
    "keys": [
        ('sliding_lambda_heave', 'float', 5.0, '1/s', "sliding: surface S = e' + lambda e (heave)", 'positive'),
        ('sliding_lambda_pitch', 'float', 5.0, '1/s', 'sliding: the same, pitch', 'positive'),
        ('sliding_phi_heave', 'float', 0.05, 'm/s', 'sliding: boundary layer sat(S / phi) (heave); 0: sign',
         'nonnegative'),
        ('sliding_phi_pitch', 'float', 0.05, 'rad/s', 'sliding: the same, pitch', 'nonnegative'),
    ],
}
CP_LAMBDA = C_OWN  # lambda (heave, pitch) [1/s]
CP_K = CP_LAMBDA + 2  # K (heave, pitch) [m/s^2, rad/s^2]
CP_PHI = CP_K + 2  # boundary layer phi (heave, pitch) [m/s, rad/s]
CP_PERIOD = CP_PHI + 2  # T [s]
CP_NTAB = CP_PERIOD + 1  # table intervals per period
CP_TAB = CP_NTAB + 1  # table rows (ntab + 1) x 6: x_b theta v_b omega a_b alpha
CP_HEAD = CP_TAB


@njit(inline="always")
def _reference(t, cp, r):
    """r[0:6] = (x_b, theta, v_b, omega, a_b, alpha) of the target orbit at t."""
    T = cp[CP_PERIOD]
    ntab = int(cp[CP_NTAB])
    dt = T / ntab
    ph = t - T * math.floor(t / T)
    x = ph / dt
    j = int(x)
    if j >= ntab:
        j = ntab - 1
    th = x - j
    a = CP_TAB + 6 * j
    b = a + 6
    u = 1.0 - th
    h00 = (1.0 + 2.0 * th) * u * u
    h10 = th * u * u * dt
    h01 = th * th * (3.0 - 2.0 * th)
    h11 = th * th * (th - 1.0) * dt
    for c in range(4):  # positions with velocities, velocities with accelerations
        r[c] = h00 * cp[a + c] + h10 * cp[a + c + 2] + h01 * cp[b + c] + h11 * cp[b + c + 2]
    for c in range(4, 6):
        r[c] = u * cp[a + c] + th * cp[b + c]


@njit(inline="always")
def law(t, y, system, dz):
    """Sliding-mode tracking of the tabulated orbit: forces into w[W_U:W_U+2], S, K, K sat(S / phi) into
    w[W_AUX:W_AUX+6]."""
    pn, rp, cp, w = system.pn, system.rp, system.cp, system.w
    for m in range(8):
        w[W_U + m] = 0.0
    if cp[C_ACTIVE] == 0.0:
        return
    r = w[0:6]
    _reference(t, cp, r)
    fh, fp = nominal_accel(t, y, pn, rp, w[W_T1:W_T1 + 8])
    acc0 = 0.0
    acc1 = 0.0
    for c in range(2):
        lam = cp[CP_LAMBDA + c]
        e = y[c] - r[c]
        ed = y[c + 4] - r[c + 2]
        S = ed + lam * e
        phi = cp[CP_PHI + c]
        sw = min(max(S / phi, -1.0), 1.0) if phi > 0.0 else (1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0))
        K = cp[CP_K + c]
        a = r[4 + c] - (fh if c == 0 else fp) - lam * ed - K * sw
        if c == 0:
            acc0 = a
        else:
            acc1 = a
        w[W_AUX + c] = S
        w[W_AUX + 2 + c] = K
        w[W_AUX + 4 + c] = K * sw
    forces_for(acc0, acc1, y, pn, w[W_U:W_U + 2])


@functools.lru_cache(maxsize=8)
def target_orbit(config):
    """The period-1 orbit the controller tracks (a :class:`~ridechaos.analysis.orbits.PeriodicOrbit`):
    the first unstable one found in the chaotic run, else the stable one the run settles on.  Raises
    :class:`~ridechaos.errors.DesignError` when Newton finds none (it does not converge, or its iterate's flow
    cannot be integrated); :class:`~ridechaos.analysis.orbits.RunFailed` when the car's own run fails."""
    from ..analysis.orbits import find_periodic_orbit, find_upos
    from ..errors import DesignError

    upos = [o for o in find_upos(config, periods_max=1) if o.k == 1]
    if upos:
        return upos[0]
    orb = find_periodic_orbit(config, shooting_fails=False)
    if not orb.success:
        raise DesignError(f"road.frequency: no period-1 target orbit found for the controller to track "
                          f"({orb.message})")
    return orb


def _table(config, orb, model) -> tuple[float, np.ndarray]:
    """(T, rows) of the target orbit on a grid of T / (2 steps_per_period)."""
    from ..analysis.orbits import flow_map

    T = model.road.period
    n = 2 * config.solver.steps_per_period
    rows = np.empty((n + 1, 6))
    x = orb.x0.copy()
    for j in range(n + 1):
        d = model.derivative(x, t=j * T / n)
        rows[j] = [x[0], x[1], x[4], x[5], d[4], d[5]]
        if j < n:
            x, _, _ = flow_map(model.system, x, t0=j * T / n, h=T / n, n_steps=1, monodromy=False)
    return T, rows


def parameters(config, model) -> np.ndarray:
    c = config.control
    orb = target_orbit(config)
    T, rows = _table(config, orb, model)
    cp = np.zeros(CP_HEAD + rows.size)
    cp[CP_LAMBDA:CP_LAMBDA + 2] = [c.sliding_lambda_heave, c.sliding_lambda_pitch]
    cp[CP_K:CP_K + 2] = [c.switching_gain_heave, c.switching_gain_pitch]
    cp[CP_PHI:CP_PHI + 2] = [c.sliding_phi_heave, c.sliding_phi_pitch]
    cp[CP_PERIOD] = T
    cp[CP_NTAB] = rows.shape[0] - 1
    cp[CP_TAB:] = rows.ravel()
    return cp

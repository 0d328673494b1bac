"""Butcher tableaux as data, checked when built.

A method is its tableau: stage nodes ``c``, coefficients ``A``, weights ``b``,
optional embedded weights ``b_hat`` (error estimate ``e = b - b_hat``), the
order, and a dense-output matrix ``P``.

Dense output convention (the same as scipy's ``RkDenseOutput``): the stage
matrix ``K`` has ``s + 1`` rows, the ``s`` stages and ``f(t1, y1)``; then

    y(t0 + theta h) = y0 + h * sum_j K[j] * sum_k P[j, k] * theta**(k + 1).

References
----------
J. C. Butcher, Numerical Methods for Ordinary Differential Equations, 3rd ed., Wiley (2016).
J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae",
J. Comput. Appl. Math. 6 (1980) 19-26, doi:10.1016/0771-050X(80)90013-3.
L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp. 46 (1986) 135-150,
doi:10.1090/S0025-5718-1986-0815836-3 (the DOPRI5 dense output).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ButcherTableau", "RK4", "DOPRI5", "get_tableau"]

#: Tolerance of the consistency checks (exact rationals stored as float64).
_CHECK_ATOL = 1e-14


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge–Kutta method.

    Parameters
    ----------
    name : str
    order : int
        Order of the propagated solution.
    c : (s,) array
    A : (s, s) array, strictly lower triangular
    b : (s,) array
    P : (s + 1, q) array
        Dense-output polynomial coefficients (see module docstring).
    b_hat : (s,) array or None
        Embedded weights of order ``error_order``; None for a fixed-step method.
    error_order : int
        Order of the embedded solution (0 when there is none).

    Raises
    ------
    ValueError
        If the tableau is inconsistent: ``sum(b) != 1``, row sums of ``A`` differ
        from ``c``, ``A`` not strictly lower triangular, the dense output does
        not reproduce ``y1`` at ``theta = 1``, or the order conditions up to
        order ``min(order, 4)`` fail.
    """

    name: str
    order: int
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    P: np.ndarray
    b_hat: np.ndarray | None = None
    error_order: int = 0
    E: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.c, dtype=np.float64)
        A = np.ascontiguousarray(self.A, dtype=np.float64)
        b = np.ascontiguousarray(self.b, dtype=np.float64)
        P = np.ascontiguousarray(self.P, dtype=np.float64)
        s = b.size
        if A.shape != (s, s) or c.shape != (s,) or P.shape[0] != s + 1:
            raise ValueError(f"{self.name}: inconsistent shapes c{c.shape} A{A.shape} b{b.shape} P{P.shape}")
        if np.any(np.triu(A) != 0):
            raise ValueError(f"{self.name}: A must be strictly lower triangular (explicit method)")
        if abs(b.sum() - 1) > _CHECK_ATOL:
            raise ValueError(f"{self.name}: sum(b) = {b.sum()!r} != 1")
        if np.max(np.abs(A.sum(axis=1) - c)) > _CHECK_ATOL:
            raise ValueError(f"{self.name}: row sums of A differ from c")
        _check_order_conditions(self.name, A, b, c, min(self.order, 4))
        b_ext = np.append(b, 0.0)
        if np.max(np.abs(P.sum(axis=1) - b_ext)) > 1e-12:
            raise ValueError(f"{self.name}: dense output at theta = 1 does not equal the step")
        E = np.zeros(s + 1)
        if self.b_hat is not None:
            b_hat = np.ascontiguousarray(self.b_hat, dtype=np.float64)
            if b_hat.shape != (s,) and b_hat.shape != (s + 1,):
                raise ValueError(f"{self.name}: b_hat has shape {b_hat.shape}")
            if abs(b_hat.sum() - 1) > _CHECK_ATOL:
                raise ValueError(f"{self.name}: sum(b_hat) != 1")
            _check_order_conditions(self.name + " (embedded)", A, b_hat[:s], c, min(self.error_order, 4)) \
                if b_hat.shape == (s,) else None
            E[: b_hat.size] = b_ext[: b_hat.size] - b_hat
            object.__setattr__(self, "b_hat", b_hat)
        for name, arr in (("c", c), ("A", A), ("b", b), ("P", P), ("E", E)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def stages(self) -> int:
        return self.b.size

    @property
    def adaptive(self) -> bool:
        return self.b_hat is not None


def _check_order_conditions(name: str, A: np.ndarray, b: np.ndarray, c: np.ndarray, order: int) -> None:
    """Butcher's order conditions up to order 4 (8 trees)."""
    conds = [(1, b.sum(), 1.0)]
    if order >= 2:
        conds.append((2, b @ c, 1 / 2))
    if order >= 3:
        conds += [(3, b @ c**2, 1 / 3), (3, b @ A @ c, 1 / 6)]
    if order >= 4:
        conds += [(4, b @ c**3, 1 / 4), (4, (b * c) @ A @ c, 1 / 8), (4, b @ A @ c**2, 1 / 12),
                  (4, b @ A @ A @ c, 1 / 24)]
    for p, got, want in conds:
        if abs(got - want) > 1e-13:
            raise ValueError(f"{name}: order-{p} condition fails ({got!r} != {want!r})")


def _hermite_P(b: np.ndarray) -> np.ndarray:
    """Cubic Hermite dense output (from y0, f0, y1, f1) written in stage form.

    With h01 = 3 theta^2 - 2 theta^3, h10 = theta - 2 theta^2 + theta^3,
    h11 = theta^3 - theta^2:  y(theta) = y0 + h01 (y1 - y0) + h h10 f0 + h h11 f1,
    and y1 - y0 = h sum_j b_j K_j, f0 = K_0, f1 = K_s.
    """
    s = b.size
    P = np.zeros((s + 1, 3))
    P[:s] = np.outer(b, [0.0, 3.0, -2.0])
    P[0] += [1.0, -2.0, 1.0]
    P[s] += [0.0, -1.0, 1.0]
    return P


_b_rk4 = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
#: Classical fourth-order Runge–Kutta (Kutta 1901), the paper's method.
RK4 = ButcherTableau(
    name="rk4",
    order=4,
    c=np.array([0.0, 0.5, 0.5, 1.0]),
    A=np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
    b=_b_rk4,
    P=_hermite_P(_b_rk4),
)

#: Dormand–Prince 5(4) with Shampine's 4th-order dense output (FSAL).
DOPRI5 = ButcherTableau(
    name="dopri5",
    order=5,
    error_order=4,
    c=np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0]),
    A=np.array([
        [0, 0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
    ]),
    b=np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]),
    # 4th-order embedded weights over the 6 stages and f(t1, y1)
    b_hat=np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]),
    P=np.array([
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ]),
)

_TABLEAUX = {t.name: t for t in (RK4, DOPRI5)}


def get_tableau(name: str) -> ButcherTableau:
    """The tableau called ``name`` (``"rk4"``, ``"dopri5"``)."""
    try:
        return _TABLEAUX[name]
    except KeyError:
        raise ValueError(f"solver.method: unknown method {name!r}; known: {', '.join(_TABLEAUX)}") from None

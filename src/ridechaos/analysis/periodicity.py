"""Period of a sequence of stroboscopic (Poincaré) samples, and the number of distinct points in it.

A forced response sampled once per forcing period T gives the sequence
s_0, s_1, .., s_{m-1} of d-dimensional states (e.g. displacements [m] and
velocities [m/s]).  A period-n orbit (a response of period n T: n = 1 the
forced harmonic response, n = 2 after a period doubling, ...) satisfies
s_{i+n} = s_i for all i; quasi-periodic and chaotic responses satisfy it for
no n.  Each component k is compared on its own scale

    tau_k = atol + rtol * (max_i s_ik - min_i s_ik),

so that states mixing units (m, rad, m/s) are judged consistently.

References
----------
T. S. Parker and L. O. Chua, *Practical Numerical Algorithms for Chaotic
Systems*, Springer (1989) (Poincaré maps of periodically forced systems and
the classification of their steady states), doi:10.1007/978-1-4612-3486-9.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["PeriodResult", "detect_period"]


@dataclass(frozen=True)
class PeriodResult:
    """Result of :func:`detect_period`.

    Attributes
    ----------
    period : int
        Smallest n in 1..max_period with residual r_n <= 1 [forcing periods];
        0 when there is none (not periodic up to ``max_period``) or when
        ``success`` is False.
    residual : float
        r_n of the detected period, or the smallest r_n when ``period`` is 0
        [1, mismatch in units of the tolerance: <= 1 means equal].
    residuals : (max_period,) array
        r_n for n = 1..max_period [1]; inf where fewer than n + 1 samples
        make no pair.
    max_period : int
    n_samples : int
    success : bool
    message : str
    """

    period: int
    residual: float
    residuals: np.ndarray
    max_period: int
    n_samples: int
    success: bool
    message: str

    def to_dataset(self):
        """The residuals as an :class:`xarray.Dataset` over the trial period n."""
        import xarray as xr

        return xr.Dataset(
            {"residual": ("n", self.residuals, {"units": "1", "long_name": "max |s[i+n]-s[i]| / tolerance"})},
            coords={"n": ("n", np.arange(1, self.max_period + 1), {"units": "forcing periods"})},
            attrs={"period": self.period, "best_residual": self.residual, "n_samples": self.n_samples,
                   "success": int(self.success), "message": self.message},
        )


def _samples(samples) -> np.ndarray:
    try:
        s = np.asarray(samples, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("samples must be an (m, d) array of real numbers") from None
    if s.ndim == 1:
        s = s[:, None]
    if s.ndim != 2 or s.shape[1] < 1:
        raise ValueError(f"samples must be an (m, d) array, got shape {np.shape(samples)}")
    if s.shape[0] < 1:
        raise ValueError("samples must hold at least one sample")
    if not np.all(np.isfinite(s)):
        raise ValueError("samples must be finite (no NaN or inf)")
    return s


def _tolerances(s: np.ndarray, rtol, atol) -> np.ndarray:
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not isinstance(value, numbers.Real) or isinstance(value, bool) or not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if rtol == 0 and atol == 0:
        raise ValueError("rtol and atol must not both be 0")
    return atol + rtol * np.ptp(s, axis=0)


def _normalised(diff: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """|diff| / tau per component; 0/0 = 0 and x/0 = inf (tau is 0 only for a constant component, atol = 0)."""
    out = np.zeros(diff.shape)
    np.divide(np.abs(diff), tau, out=out, where=tau > 0)
    out[(tau == 0) & (diff != 0)] = np.inf
    return out


def detect_period(samples, *, max_period: int = 8, rtol: float = 1e-6, atol: float = 1e-9) -> PeriodResult:
    """Smallest period n <= max_period of a sequence of stroboscopic samples.

    Parameters
    ----------
    samples : (m, d) array_like
        m stroboscopic samples (one per forcing period) of a d-dimensional
        state, transient already discarded: every sample takes part.  A 1-D
        array is read as d = 1.
    max_period : int, keyword-only
        Largest period tried [forcing periods], >= 1.  Needs
        m >= 2 max_period samples, else ``success`` is False.
    rtol : float, keyword-only
        Tolerance relative to each component's range over the samples [1].
    atol : float, keyword-only
        Absolute tolerance [units of the samples]; rtol and atol >= 0, not
        both 0.

    Returns
    -------
    PeriodResult
        ``period`` = smallest n with r_n <= 1, else 0.

    Raises
    ------
    ValueError
        ``samples`` not a finite 2-D (or 1-D) array, or an option out of range.

    Notes
    -----
    For each trial n the normalised mismatch over all m - n pairs is

        r_n = max_{0 <= i < m-n} max_k |s_{i+n,k} - s_{i,k}| / tau_k,   tau_k = atol + rtol (max_i s_ik - min_i s_ik),

    and the period is the smallest n with r_n <= 1.  A period-n orbit also
    has r_{2n} <= 1, ...; taking the smallest n reports its prime period.
    With m >= 2 max_period every comparison spans at least max_period
    pairs, so a coincidental near-return over a few samples is not taken
    for a period.

    References
    ----------
    T. S. Parker and L. O. Chua, *Practical Numerical Algorithms for Chaotic
    Systems*, Springer (1989), doi:10.1007/978-1-4612-3486-9.
    """
    s = _samples(samples)
    if not isinstance(max_period, numbers.Integral) or isinstance(max_period, bool) or max_period < 1:
        raise ValueError(f"max_period must be an integer >= 1, got {max_period!r}")
    max_period = int(max_period)
    tau = _tolerances(s, rtol, atol)
    m = s.shape[0]
    residuals = np.full(max_period, np.inf)
    for n in range(1, min(max_period, m - 1) + 1):
        residuals[n - 1] = float(np.max(_normalised(s[n:] - s[:-n], tau)))
    best = float(np.min(residuals))

    if m < 2 * max_period:
        return PeriodResult(period=0, residual=best, residuals=residuals, max_period=max_period, n_samples=m,
                            success=False,
                            message=f"too few samples: need >= 2 * max_period = {2 * max_period}, got {m}")
    hits = np.flatnonzero(residuals <= 1.0)
    if hits.size:
        n = int(hits[0]) + 1
        return PeriodResult(period=n, residual=float(residuals[n - 1]), residuals=residuals, max_period=max_period,
                            n_samples=m, success=True, message=f"period {n}")
    return PeriodResult(period=0, residual=best, residuals=residuals, max_period=max_period, n_samples=m,
                        success=True, message=f"not periodic with period <= {max_period} (best residual {best:.3g})")

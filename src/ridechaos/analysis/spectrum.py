"""Power spectrum of a uniformly sampled response: Welch PSD, its largest peaks and a broadband measure.

The one-sided power spectral density S_xx(f) [units of x^2 / Hz] is
estimated with Welch's method (:func:`scipy.signal.welch`: segments of
``nperseg`` samples, 50 % overlap, a window, the mean of each segment
removed, density scaling) so that sum_k S_xx(f_k) df approximates the
variance of x, by Parseval's theorem.

Periodic motion puts its power into narrow lines at the forcing frequency,
its harmonics and (after period doubling) subharmonics; chaotic motion
spreads a large part of it over a broadband continuum.  The
*broadband fraction* condenses this into one number (see
:func:`power_spectrum`).

References
----------
P. D. Welch, "The use of fast Fourier transform for the estimation of power
spectra: a method based on time averaging over short, modified
periodograms", IEEE Trans. Audio Electroacoust. 15 (1967) 70–73,
doi:10.1109/TAU.1967.1161901.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_PEAKS", "PEAK_HALF_WIDTH_BINS", "SpectrumResult", "power_spectrum", "state_spectrum"]

#: Largest number of peaks reported (and masked by the broadband fraction).
MAX_PEAKS = 10
#: Half-width [bins] of the band around each peak counted as narrow-band power.
PEAK_HALF_WIDTH_BINS = 3
#: Largest relative deviation of the sample times from a uniform grid.
_JITTER_RTOL = 1e-9
#: Fewest samples accepted.
_MIN_SAMPLES = 16


@dataclass(frozen=True)
class SpectrumResult:
    """Result of :func:`power_spectrum`.

    Attributes
    ----------
    frequency_hz : (n_f,) array
        Frequencies f_k = k fs / nperseg, k = 0 .. nperseg // 2 [Hz].
    psd : (n_f,) array
        One-sided power spectral density [units of x^2 / Hz].
    peaks_hz : (n_p,) array, n_p <= 10
        Frequencies of the largest local maxima of ``psd`` [Hz], largest
        power first.
    peaks_psd : (n_p,) array
        ``psd`` at those peaks [units of x^2 / Hz].
    broadband_fraction : float
        Fraction of the total power outside +-3 bins of the peaks, in [0, 1]
        [1]; 0.0 when ``success`` is False.
    total_power : float
        sum_k psd_k df, the estimated variance of x [units of x^2].
    sample_rate_hz : float
        fs = 1 / dt [Hz].
    nperseg : int
        Welch segment length [samples].
    success : bool
    message : str
    """

    frequency_hz: np.ndarray
    psd: np.ndarray
    peaks_hz: np.ndarray
    peaks_psd: np.ndarray
    broadband_fraction: float
    total_power: float
    sample_rate_hz: float
    nperseg: int
    success: bool
    message: str

    def to_dataset(self):
        """The spectrum as an :class:`xarray.Dataset` over frequency, the peaks over a peak index."""
        import xarray as xr

        return xr.Dataset(
            {
                "psd": ("frequency", self.psd, {"units": "x^2/Hz", "long_name": "one-sided Welch PSD"}),
                "peak_frequency": ("peak", self.peaks_hz, {"units": "Hz"}),
                "peak_psd": ("peak", self.peaks_psd, {"units": "x^2/Hz"}),
            },
            coords={"frequency": ("frequency", self.frequency_hz, {"units": "Hz"}),
                    "peak": np.arange(self.peaks_hz.size)},
            attrs={"broadband_fraction": self.broadband_fraction, "total_power": self.total_power,
                   "sample_rate_hz": self.sample_rate_hz, "nperseg": self.nperseg,
                   "success": int(self.success), "message": self.message},
        )


def _default_nperseg(n: int) -> int:
    """min(n, max(256, the largest power of two <= n / 8)): about 15 half-overlapping segments."""
    return min(n, max(256, 1 << max(int(math.floor(math.log2(max(n / 8, 1)))), 0)))


def power_spectrum(t, x, *, nperseg: int | None = None, window: str = "hann") -> SpectrumResult:
    """Welch power spectral density of a uniformly sampled signal, its peaks and its broadband fraction.

    Parameters
    ----------
    t : (N,) array_like
        Sample times [s], strictly increasing and uniform: the largest
        deviation from the grid t_0 + i dt, dt = (t_{N-1} - t_0)/(N - 1), must
        be below 1e-9 dt (plus the rounding of t itself, 8 eps max|t|).
    x : (N,) array_like
        Signal [any unit, written x], finite, N >= 16.
    nperseg : int or None, keyword-only
        Welch segment length [samples], 8 <= nperseg <= N.  None gives
        min(N, max(256, largest power of two <= N/8)), i.e. about 15
        half-overlapping segments for long records.  The bin width is
        df = fs / nperseg [Hz].
    window : str, keyword-only
        Window name understood by :func:`scipy.signal.get_window`.

    Returns
    -------
    SpectrumResult
        ``success`` is False (broadband fraction 0.0, no peaks) when x is
        constant, i.e. has no power to split.

    Raises
    ------
    ValueError
        Non-uniform or non-increasing ``t``, mismatched or non-finite
        input, ``nperseg`` out of range or an unknown ``window``.

    Notes
    -----
    Welch's estimate averages the modified periodograms of the segments,

        S_xx(f_k) = 2 < |sum_m w_m (x_m - xbar) exp(-2 pi i k m / nperseg)|^2 >_segments / (fs sum_m w_m^2),

    (the factor 2 folds negative frequencies; not at f = 0 and Nyquist),
    so that sum_k S_xx(f_k) df ~ var(x): a sine of amplitude A gives A^2/2.

    Peaks are the local maxima of S_xx (:func:`scipy.signal.find_peaks`),
    the 10 with the most power, reported largest first.

    Broadband fraction: with P = sum_k S_xx(f_k) and B the set of bins within
    +-3 bins of any of the (up to) 10 peaks,

        b = sum_{k not in B} S_xx(f_k) / P  in [0, 1].

    A line spectrum (periodic motion: forcing frequency, harmonics,
    subharmonics, at most 10 lines) has nearly all its power in the window's
    main lobes (+-2 bins for Hann), so b ~ 0 (Hann side-lobe leakage only).
    A continuous spectrum (chaos, noise) keeps most of its power outside
    the at most 70 masked bins: for white noise b -> 1 - 70 / n_f, so b is
    only informative when the spectrum has many more than 70 bins
    (nperseg >> 140).

    References
    ----------
    P. D. Welch, IEEE Trans. Audio Electroacoust. 15 (1967) 70–73,
    doi:10.1109/TAU.1967.1161901.
    """
    from scipy.signal import find_peaks, get_window, welch

    try:
        tt = np.asarray(t, dtype=float)
        xx = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("t and x must be 1-D arrays of real numbers") from None
    if tt.ndim != 1:
        raise ValueError(f"t must be 1-D, got shape {tt.shape}")
    if xx.shape != tt.shape:
        raise ValueError(f"x must have the shape of t {tt.shape}, got {xx.shape}")
    n = tt.size
    if n < _MIN_SAMPLES:
        raise ValueError(f"t must have at least {_MIN_SAMPLES} samples, got {n}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx))):
        raise ValueError("t and x must be finite (no NaN or inf)")
    dt = (tt[-1] - tt[0]) / (n - 1)
    if not (dt > 0.0 and np.all(np.diff(tt) > 0.0)):
        raise ValueError("t must be strictly increasing")
    jitter = float(np.max(np.abs(tt - (tt[0] + dt * np.arange(n))))) / dt
    allowed = _JITTER_RTOL + 8 * np.finfo(float).eps * float(np.max(np.abs(tt))) / dt
    if jitter > allowed:
        raise ValueError(f"t must be uniformly sampled: relative jitter {jitter:.3g} exceeds {allowed:.3g}")
    if nperseg is None:
        seg = _default_nperseg(n)
    elif isinstance(nperseg, numbers.Integral) and not isinstance(nperseg, bool) and 8 <= nperseg <= n:
        seg = int(nperseg)
    else:
        raise ValueError(f"nperseg must be None or an integer in [8, {n}], got {nperseg!r}")
    try:
        win = get_window(window, seg)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"window {window!r} is not a scipy.signal window: {exc}") from None

    fs = 1.0 / dt
    freq, psd = welch(xx, fs=fs, window=win, nperseg=seg, detrend="constant", scaling="density")
    df = fs / seg
    total = float(np.sum(psd) * df)
    empty = np.zeros(0)
    scale = float(np.max(np.abs(xx)))
    if np.ptp(xx) <= 16 * np.finfo(float).eps * scale or not total > 0.0:
        return SpectrumResult(frequency_hz=freq, psd=psd, peaks_hz=empty, peaks_psd=empty, broadband_fraction=0.0,
                              total_power=total, sample_rate_hz=fs, nperseg=seg, success=False,
                              message="constant signal: no power to split into peaks and broadband")

    idx, _ = find_peaks(psd)
    idx = idx[np.argsort(psd[idx], kind="stable")[::-1][:MAX_PEAKS]]
    narrow = np.zeros(psd.size, dtype=bool)
    for k in idx:
        narrow[max(k - PEAK_HALF_WIDTH_BINS, 0):k + PEAK_HALF_WIDTH_BINS + 1] = True
    broadband = float(np.clip(np.sum(psd[~narrow]) / np.sum(psd), 0.0, 1.0))
    message = "completed" if idx.size else "completed; the PSD has no local maximum"
    return SpectrumResult(frequency_hz=freq, psd=psd, peaks_hz=freq[idx], peaks_psd=psd[idx],
                          broadband_fraction=broadband, total_power=total, sample_rate_hz=fs, nperseg=seg,
                          success=True, message=message)


def state_spectrum(config, state: str = "x_b", *, transient_periods: int = 200, periods: int = 500):
    """Welch spectrum of one state of the car and the 0-1 test of its stroboscopic samples, after
    ``transient_periods``: one run of ``transient_periods + periods`` forcing periods sampled 40 times per
    period.  Returns (:class:`SpectrumResult`, the 0-1 test result, the run)."""
    from ..config import ConfigError
    from ..models.halfcar import STATE_NAMES
    from ..simulation import simulate
    from .chaos01 import zero_one_test

    if state not in STATE_NAMES:
        raise ConfigError(f"--state: unknown state {state!r}; one of {', '.join(STATE_NAMES)}")
    if not periods >= 10:
        raise ConfigError(f"--periods: need at least 10 forcing periods for a spectrum, got {periods}")
    if not transient_periods >= 0:
        raise ConfigError(f"--transient: must be >= 0, got {transient_periods}")
    k = STATE_NAMES.index(state)
    run = simulate(config, periods=transient_periods + periods,
                   output_stride=max(1, config.solver.steps_per_period // 40))
    if not run.success:
        return None, None, run
    t0 = transient_periods * run.period
    sel = run.time >= t0 - 1e-9
    spec = power_spectrum(run.time[sel], run.states[sel, k])
    z = zero_one_test(run.strobe_states[run.strobe_time >= t0 - 1e-9, k])
    return spec, z, run


def spectrum_summary(spec: SpectrumResult, z, state: str) -> dict:
    """The JSON summary of :func:`state_spectrum`'s result: the peaks [Hz], the broadband fraction and the
    0-1 test's K."""
    return {"state": state, "peaks_hz": [float(f) for f in spec.peaks_hz],
            "broadband_fraction": float(spec.broadband_fraction), "k_01": float(z.k) if z.success else None,
            "success": bool(spec.success and z.success), "message": f"{spec.message}; {z.message}"}

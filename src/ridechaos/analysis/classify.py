"""Regime classification: periodic-n, quasi-periodic, chaotic, or diverged / non-physical, with the evidence.

Evidence per run: the stroboscopic period (samples repeating after n <= 8
forcing periods, to a fraction of the motion's amplitude), the largest
Lyapunov exponent with its 95 % band, the 0-1 test K of the stroboscopic
x_b samples, and the Welch spectrum of x_b (its broadband fraction).

Rules, in order:

1. ``diverged`` if the run failed (non-finite or beyond the bound);
2. ``non-physical`` if the motion leaves the model's validity (:func:`ridechaos.validity.check`: pitch,
   travel, bottoming on the stops, wheel lift-off, a bilateral tire in tension, tire load) -- never
   called chaotic; the flags are named (``flags``) and what the motion would be is kept (``dynamics``);
3. ``periodic-n`` if the stroboscopic samples repeat with period n <= 8, or,
   unless the exponent's band lies above 0, if they *converge* to a period-n
   orbit without having reached it yet (a slow transient: see below), the
   smallest such n;
4. ``chaotic`` if the exponent's band lies above 0 and the 0-1 test does not
   say regular (K > 0.5, or K not computable); where it does (K <= 0.5) the
   two disagree and the label is ``unresolved``: a finite-time exponent
   measured over a transiently chaotic approach to an orbit is positive while
   the samples already look regular (at the defaults, 4.525 Hz over 200 + 500
   periods: band [0.004, 0.042] 1/s, K = -0.15, period-2 after 1000 periods);
   the spectrum is reported, not required;
5. ``quasi-periodic`` if the exponent's band contains 0 and K < 0.5;
6. ``unresolved`` otherwise (e.g. a long transient or a period > 8), with the evidence.

The constructed-signal core :func:`classify_samples` applies rules 3-5 to
given samples and exponent band.

Slow transients.  The car's body modes are lightly damped: near 4 Hz the
largest exponent is about -0.2 1/s, so a transient shrinks by only
exp(-0.2 T) ~ 0.95 per forcing period and the samples of a short run have not
settled to the tolerance (``PERIOD_TOL``) yet; the free-mode oscillation left
in them can even alias into an apparent period 2, 3 or 5 (seen at 2.8, 3.1 and
3.8 Hz after 100 periods, all period-1 after 1100).  The samples converge to a
period-n orbit when the n-step differences d_j = max |s_{j+n} - s_j| (scaled)
decay geometrically to 0 (their sum, the distance still to go, is then
finite); a negative exponent, the map's contraction, is the same fact seen in
the tangent space, so the rule is skipped only when the exponent says chaos.
It fits log10 d_j against j: converging when the fitted decrease over the
window is at least ``CONVERGE_DECADES`` and the later half of the window still
decays at no less than half the overall rate (so a difference levelling off at
a non-zero plateau, a period-2n orbit seen with step n, is not taken for
convergence).  The label then carries the evidence (the decay rate per period,
about how many more transient periods would have settled the window) and
``converging`` is set; a longer run gives the same label with the samples
settled.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..config import Config, ConfigError
from ..validity import names as validity_names
from .chaos01 import zero_one_test
from .periodicity import detect_period

__all__ = ["Classification", "classify", "classify_samples", "converging_period", "LABELS"]

#: Samples repeat to this fraction of each component's amplitude.
PERIOD_TOL = 2e-3
#: The 0-1 test's K above which it indicates chaos (Gottwald & Melbourne 2009: K -> 1), below which regular.
K_CHAOS = 0.5
#: Least fitted decrease of the n-step differences over the window [decades] to call the samples converging.
CONVERGE_DECADES = 0.5
#: The regime codes; ``no-design`` marks a controlled map's point whose controller has no design there (not run).
LABELS = ("periodic-1", "periodic-2", "periodic-3", "periodic-4", "periodic-5", "periodic-6", "periodic-7",
          "periodic-8", "quasi-periodic", "chaotic", "unresolved", "non-physical", "diverged", "no-design")


@dataclass(frozen=True)
class Classification:
    """The regime of one run and the evidence behind it.

    Attributes
    ----------
    label : str
        One of :data:`LABELS`.
    period : int
        Stroboscopic period (0: none up to 8).
    lyapunov, lyapunov_band : float, (float, float) [1/s]
        Largest exponent and its 95 % band (NaN when not computed).
    k_01 : float
        0-1 test K of the stroboscopic samples (NaN when not computed).
    broadband_fraction : float
        Spectral power outside the main peaks (NaN when not computed).
    reasons : tuple of str
        Why the label was chosen.
    success, message
    converging : bool
        ``periodic-n`` from converging, not yet settled, samples (a slow transient).
    flags : tuple of str
        The validity flags (:data:`ridechaos.validity.FLAG_NAMES`) of a ``non-physical`` motion.
    dynamics : str
        The label rules 3-6 give the motion regardless of its validity (what a ``non-physical`` motion
        would be called if it were valid); "" where not classified.
    """

    label: str
    period: int
    lyapunov: float
    lyapunov_band: tuple
    k_01: float
    broadband_fraction: float
    reasons: tuple
    success: bool = True
    message: str = "completed"
    converging: bool = False
    flags: tuple = ()
    dynamics: str = ""

    def summary(self) -> dict:
        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)

        out = {"label": self.label, "period": self.period, "largest_lyapunov_exponent": num(self.lyapunov),
               "lyapunov_band": [num(x) for x in self.lyapunov_band], "k_01": num(self.k_01),
               "broadband_fraction": num(self.broadband_fraction), "reasons": list(self.reasons),
               "converging": self.converging, "success": self.success, "message": self.message,
               "validity_flags": list(self.flags), "dynamics": self.dynamics}
        why = {"largest_lyapunov_exponent": "no exponent: the Lyapunov run failed or was not made",
               "lyapunov_band": "no exponent: the Lyapunov run failed or was not made",
               "k_01": "the 0-1 test was inconclusive (too few, or constant, stroboscopic samples)",
               "broadband_fraction": "no spectrum was computed"}
        out["undefined"] = {k: why[k] for k in why if out[k] is None or (isinstance(out[k], list) and None in out[k])}
        return out

    def to_dataset(self):
        import xarray as xr

        def attr(v):
            if isinstance(v, bool):
                return int(v)
            if isinstance(v, (list, tuple)):
                return "; ".join(map(str, v))
            return v

        return xr.Dataset(attrs={k: attr(v) for k, v in self.summary().items() if v is not None and k != "undefined"})


def converging_period(x: np.ndarray, n: int) -> tuple[bool, float, float]:
    """Do the scaled samples ``x`` (m, d) converge to a period-``n`` orbit?  (module docstring)

    Returns ``(converging, rate, extra)``: the fitted decay of the n-step differences
    [decades per sample], and about how many more transient samples would have put the whole
    window within ``PERIOD_TOL`` (the fitted line reaching it at the window's start).
    """
    d = np.max(np.abs(x[n:] - x[:-n]), axis=1)
    if d.size < 16 or not np.all(np.isfinite(d)):
        return False, np.nan, np.nan
    y = np.log10(np.maximum(d, 1e-15))  # an exact repeat is round-off, not a decade-long drop
    j = np.arange(d.size, dtype=float)
    slope, icpt = np.polyfit(j, y, 1)
    half = d.size // 2
    late = np.polyfit(j[half:], y[half:], 1)[0]
    ok = bool(slope < 0 and -slope * (d.size - 1) >= CONVERGE_DECADES and late <= 0.5 * slope)
    extra = max(0.0, (np.log10(PERIOD_TOL) - icpt) / slope) if slope < 0 else np.inf
    return ok, float(slope), float(extra)


def classify_samples(samples: np.ndarray, *, scale: np.ndarray | None = None, lyapunov_band: tuple | None = None,
                     k_01: float | None = None, broadband_fraction: float = np.nan,
                     zero_one_if_needed: bool = False) -> Classification:
    """Classify from stroboscopic samples (m, d) and, optionally, the largest exponent's band [1/s].

    ``scale`` (d,): the motion's amplitude per component (max |.| over the run), against which
    samples are compared (default: max |sample|).  Without an exponent, K of the 0-1 test
    decides between chaotic (K > 0.5) and quasi-periodic.  ``zero_one_if_needed``: run the 0-1 test
    (when ``k_01`` is not given) only where the label depends on it, i.e. where no period is found;
    a periodic result then has ``k_01`` NaN and no K among its reasons, with the same label and
    period (a map, which keeps neither, saves the test on its periodic points).
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim == 1:
        samples = samples[:, None]
    if samples.shape[0] < 16 or not np.all(np.isfinite(samples)):
        raise ConfigError("samples: need >= 16 finite stroboscopic samples")
    amp = np.max(np.abs(samples), axis=0) if scale is None else np.asarray(scale, dtype=float)
    period = detect_period(samples / np.maximum(amp, 1e-300), rtol=0.0, atol=PERIOD_TOL).period
    lo, hi = lyapunov_band if lyapunov_band is not None else (np.nan, np.nan)
    lam = 0.5 * (lo + hi) if lyapunov_band is not None else np.nan
    reasons = []
    converging = False
    if not (np.isfinite(lo) and lo > 0) and period != 1:  # unless the exponent says chaos
        x = samples / np.maximum(amp, 1e-300)
        for n in range(1, (period or 9)):
            if period and period % n:
                continue
            ok, rate, extra = converging_period(x, n)
            if ok:
                converging = True
                if period:
                    reasons.append(f"the samples repeat after {period} periods to the tolerance, but converge to a "
                                   f"period-{n} orbit (a decaying free oscillation)")
                period = n
                reasons.append(f"stroboscopic samples converge to a period-{n} orbit: their {n}-step differences "
                               f"shrink by {-rate:.3g} decades per forcing period (about {extra:.0f} more "
                               f"transient periods would put them within the tolerance {PERIOD_TOL:g})"
                               + (f"; exponent band [{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) else ""))
                break
    if k_01 is None and (period == 0 or not zero_one_if_needed):  # the labels below read K only without a period
        z = zero_one_test(samples[:, 0])
        k_01 = z.k if z.success else np.nan
    elif k_01 is None:
        k_01 = np.nan
    if period > 0:
        label = f"periodic-{period}"
        if not converging:
            reasons.append(f"stroboscopic samples repeat after {period} period(s)")
    elif np.isfinite(lo) and lo > 0 and np.isfinite(k_01) and k_01 <= K_CHAOS:
        label = "unresolved"
        reasons.append(f"the exponent and the 0-1 test disagree: band [{lo:.4g}, {hi:.4g}] 1/s above 0, yet K = "
                       f"{k_01:.3f} <= {K_CHAOS} (transient chaos, or a window too short: run longer)")
    elif np.isfinite(lo) and lo > 0:
        label = "chaotic"
        reasons.append(f"largest Lyapunov exponent {lam:.4g} 1/s, band [{lo:.4g}, {hi:.4g}] above 0")
    elif np.isfinite(lo) and hi < 0:
        label = "unresolved"
        reasons.append(f"not periodic up to 8, yet exponent band [{lo:.4g}, {hi:.4g}] below 0 (transient or long period)")
    elif np.isfinite(k_01) and k_01 > K_CHAOS and not np.isfinite(lo):
        label = "chaotic"
        reasons.append(f"0-1 test K = {k_01:.3f} > {K_CHAOS} (no exponent given)")
    elif np.isfinite(k_01) and k_01 <= K_CHAOS:
        label = "quasi-periodic"
        reasons.append(f"not periodic up to 8; 0-1 test K = {k_01:.3f} <= {K_CHAOS}"
                       + (f"; exponent band [{lo:.4g}, {hi:.4g}] contains 0" if np.isfinite(lo) else ""))
    else:
        label = "unresolved"
        reasons.append("not periodic up to 8; evidence inconclusive")
    if np.isfinite(k_01):
        reasons.append(f"0-1 test K = {k_01:.3f}")
    return Classification(label, period, lam, (lo, hi), float(k_01), float(broadband_fraction), tuple(reasons),
                          converging=converging)


def classify(config: Config, *, transient_periods: int = 200, periods: int = 500) -> Classification:
    """Classify the steady regime of the half car of ``config`` (module docstring)."""
    from ..models.halfcar import HalfCar
    from ..simulation import simulate
    from .lyapunov import lyapunov
    from .spectrum import power_spectrum

    if transient_periods < 0 or periods < 16:
        raise ConfigError(f"--transient/--periods: need transient >= 0 and periods >= 16, got {transient_periods!r}, "
                          f"{periods!r}")
    if HalfCar.from_config(config).road.period is None:
        raise ConfigError(f"road.kind: classification needs a periodic road, got {config.road.kind!r}")
    T = HalfCar.from_config(config).road.period
    start = transient_periods * T
    run = simulate(config, periods=transient_periods + periods, output_stride=max(1, config.solver.steps_per_period // 40),
                   window=(start, (transient_periods + periods) * T))
    nan = (np.nan, np.nan)
    if not run.success:
        return Classification("diverged", 0, np.nan, nan, np.nan, np.nan, (run.message,))
    w0 = start
    sel = run.time >= w0 - 1e-9
    flags = run.flags()  # over the window, at every step (ridechaos.validity)
    strobe = run.strobe_states[run.strobe_time >= w0 - 1e-9]
    lle = lyapunov(config, transient_periods=transient_periods, periods=periods)
    spec = power_spectrum(run.time[sel], run.states[sel, 0])
    bb = spec.broadband_fraction if spec.success else np.nan
    band = tuple(lle.band[0]) if lle.success else None
    scale = np.max(np.abs(run.states[sel]), axis=0)
    core = classify_samples(strobe, scale=scale, lyapunov_band=band, broadband_fraction=bb)
    if flags:
        return Classification("non-physical", core.period, core.lyapunov, core.lyapunov_band, core.k_01, bb,
                              tuple(f.message for f in flags) + core.reasons, converging=core.converging,
                              flags=tuple(validity_names(flags)), dynamics=core.label)
    return replace(core, dynamics=core.label)

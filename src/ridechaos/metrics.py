"""Performance metrics of a controlled run (the source paper's Figures 4-6 and eq. 14, and ride comfort).

All metrics are computed on the controlled part t >= t_on of a run's trajectory unless stated.

* settling time: the first time after t_on from which the period error |x_b(t) - x_b(t - T)| stays
  below ``control.settle_tolerance`` (and, the same for the distance to the final orbit);
* overshoot: max |x_b| after t_on over the final orbit's max |x_b|, minus 1;
* actuator force RMS and peak, front and rear (Figure 4); suspension working space (SWS: the
  deflection from static) peak and RMS (Figure 5);
* power by the paper's eq. (14), P = (1/T_sim) int U SWS dt (front, rear; the paper: 1.2117 kW,
  0.4114 kW) - dimensionally a force times a length per time, as written; eq. (14) read with the
  suspension velocity, P_v = (1/T_sim) int |U dSWS/dt| dt [W], a power; and the mechanical power
  U dX/dt (mean, mean of the positive part), energy int |U dX/dt| dt (Figure 6);
* chattering index: mean-square force above ``chatter_cutoff_hz`` [N^2] (Welch-free periodogram);
* ISO 2631-1 Wk-weighted RMS body acceleration [m/s^2];
* dynamic tire load RMS(N - N_static) / N_static and the lift-off time fraction per wheel;
* actuator saturation: the time [s] and the fraction of time the commanded force exceeds
  ``control.force_limit`` (0 when there is no limit);
* chaos: the stroboscopic samples converge (their last increments below the tolerance and
  shrinking) and the closed-loop largest Lyapunov exponent (when computed) is negative.

A metric that cannot be defined (a settling time that never came, an exponent not computed) is NaN
(null in JSON), and ``undefined`` names it with the reason (:func:`explain_undefined`); ``settled``
says whether the settling time exists.

Ride metrics of any run (issue 22; ISO 2631-1:1997 weightings Wk and We, VDV, MTVV, crest factor, vibration
total value, comfort reaction; tire dynamic load coefficient; suspension travel): :func:`ride_metrics` and the
functions after it, pure numpy/scipy on uniformly sampled series.
"""

from __future__ import annotations

import math

import numpy as np

from . import registry
from .config import ConfigError

__all__ = ["iso2631_wk", "wk_weighted_rms", "settling_time", "strobe_converged_many", "chattering_index", "control_metrics", "gain_bound",
           "explain_undefined", "UNDEFINED_REASONS", "chaos_removed"]

#: ISO 2631-1:1997 Annex A, weighting Wk (vertical, seated): band limits and weighting poles.
WK = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91)
#: Default cutoff of the chattering index [Hz]: above the wheel-hop modes (~9.5-9.8 Hz) with margin.
CHATTER_CUTOFF_HZ = 30.0


def iso2631_wk(f: np.ndarray) -> np.ndarray:
    """Complex frequency response of the ISO 2631-1 Wk weighting at frequencies f [Hz].

    W = H_h H_l H_t H_s with s = j 2 pi f:
    H_h = s^2 / (s^2 + w1 s sqrt2 + w1^2) (high pass), H_l = w2^2 / (s^2 + w2 s sqrt2 + w2^2) (low pass),
    H_t = (1 + s / w3) / (1 + s / (w4 Q4) + s^2 / w4^2) (acceleration-velocity transition),
    H_s = (s^2 + s w5 / Q5 + w5^2) / (s^2 + s w6 / Q6 + w6^2) (upward step: (f5 / f6)^2 below f5, 1 above f6),
    which gives the standard's tabulated |Wk| (0.482 at 1 Hz, 0.967 at 4 Hz, 1.036 at 8 Hz, 0.769 at 16 Hz).
    """
    s = 2j * math.pi * np.asarray(f, dtype=float)
    w = {k: 2 * math.pi * v for k, v in WK.items() if k.startswith("f")}
    q4, q5, q6 = WK["q4"], WK["q5"], WK["q6"]
    r2 = math.sqrt(2.0)
    hh = s**2 / (s**2 + w["f1"] * s * r2 + w["f1"] ** 2)
    hl = w["f2"] ** 2 / (s**2 + w["f2"] * s * r2 + w["f2"] ** 2)
    ht = (1 + s / w["f3"]) / (1 + s / (w["f4"] * q4) + s**2 / w["f4"] ** 2)
    hs = (s**2 + s * w["f5"] / q5 + w["f5"] ** 2) / (s**2 + s * w["f6"] / q6 + w["f6"] ** 2)
    return hh * hl * ht * hs


def wk_weighted_rms(acc: np.ndarray, dt: float) -> float:
    """RMS [m/s^2] of the Wk-weighted acceleration, weighting applied in the frequency domain."""
    a = np.asarray(acc, dtype=float) - np.mean(acc)
    n = a.size
    if n < 2:
        return math.nan
    A = np.fft.rfft(a)
    f = np.fft.rfftfreq(n, dt)
    W = np.abs(iso2631_wk(f))
    W[0] = 0.0
    p = np.abs(A * W) ** 2
    p[1:-1 if n % 2 == 0 else None] *= 2
    return float(math.sqrt(p.sum() / n**2))


def chattering_index(u: np.ndarray, dt: float, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> float:
    """Mean square [N^2] of the part of u above ``cutoff_hz`` (periodogram, Parseval)."""
    x = np.asarray(u, dtype=float)
    n = x.size
    if n < 2:
        return math.nan
    X = np.fft.rfft(x)
    f = np.fft.rfftfreq(n, dt)
    p = np.abs(X) ** 2
    p[1:-1 if n % 2 == 0 else None] *= 2
    return float(p[f > cutoff_hz].sum() / n**2)


def last_quarter(n: int) -> int:
    """How many of ``n`` stroboscopic samples (or increments) make "the last quarter" over which convergence
    is judged: n // 4, at least 2 (every strobe-convergence verdict of the package uses this window)."""
    return max(2, n // 4)


def strobe_converged(samples: np.ndarray, tol: float) -> tuple[bool, float | None]:
    """Whether stroboscopic samples (m, 8) of a controlled run converge to one point: every increment
    max_i |s_k+1,i - s_k,i| of the last quarter (at least 2) is <= ``tol`` [m, rad]; with the last increment.
    (False, None) for fewer than 8 samples."""
    if samples.shape[0] < 8:
        return False, None
    inc = np.max(np.abs(np.diff(samples, axis=0)), axis=1)
    q = last_quarter(inc.size)
    return bool(inc[-q:].max() <= tol), float(inc[-1])


def strobe_converged_many(samples: np.ndarray, tol: float) -> np.ndarray:
    """:func:`strobe_converged`'s verdict for each of N runs at once, samples (N, m, 8): bool (N,), the same
    verdict run by run (a NaN increment fails, as there)."""
    if samples.shape[1] < 8:
        return np.zeros(samples.shape[0], dtype=bool)
    inc = np.max(np.abs(np.diff(samples, axis=1)), axis=2)
    q = last_quarter(inc.shape[1])
    return np.max(inc[:, -q:], axis=1) <= tol


def settling_time(t: np.ndarray, err: np.ndarray, tol: float, t_on: float) -> float:
    """Time after t_on [s] from which err stays <= tol; NaN if it never settles."""
    k = t >= t_on
    tt, ee = t[k], err[k]
    if tt.size == 0 or ee[-1] > tol:
        return math.nan
    bad = np.nonzero(ee > tol)[0]
    if bad.size == 0:
        return 0.0
    return float(tt[min(bad[-1] + 1, tt.size - 1)] - t_on)


def chaos_removed(strobe_converged: bool, lle: float | None) -> bool:
    """The verdict of a controlled run: its stroboscopic samples converge to one point (the last quarter's
    increments below ``control.settle_tolerance``, :func:`strobe_converged`) and, when it was estimated, the
    closed loop's largest Lyapunov exponent is negative."""
    return bool(strobe_converged and (lle is None or lle < 0))


def control_metrics(run, *, nominal=None, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> dict:
    """The metrics of a :class:`~ridechaos.control.closedloop.ControlledRun` (module docstring)."""
    t, y = run.t, run.y
    out = {"controller": run.controller, "status": run.status.message, "success": run.success,
           "t_on_s": run.t_on, "forcing_period_s": run.T, "tau_s": run.tau}
    if t.size < 3 or np.count_nonzero(t >= run.t_on - 1e-12) < 2:
        # the run failed at once, or before the switch-on: nothing controlled to measure, the chaos not removed
        return explain_undefined(out | {"strobe_converged": False, "chaos_removed": False, "settled": False,
                                        "largest_lyapunov_exponent": None})
    dt = float(t[1] - t[0])
    lag = int(round(run.T / dt))
    ctrl = t >= run.t_on - 1e-12
    tc = t[ctrl]
    xb = y[:, 0]
    # period error |x(t) - x(t - T)| on the output grid
    perr = np.full(t.size, np.nan)
    if 0 < lag < t.size:
        perr[lag:] = np.abs(xb[lag:] - xb[:-lag])
    tol = run.config.control.settle_tolerance
    out["settling_time_s"] = settling_time(t, np.nan_to_num(perr, nan=np.inf), tol, run.t_on)
    # approach to the final orbit: the last period repeated
    if lag > 0 and tc.size > 2 * lag:
        ref = xb[-lag:]
        idx = np.arange(t.size) - (t.size - lag)
        dist = np.abs(xb - ref[idx % lag])
        out["settling_time_orbit_s"] = settling_time(t, dist, tol, run.t_on)
        final_amp = float(np.max(np.abs(ref)))
        out["final_orbit_max_abs_x_b_m"] = final_amp
        out["overshoot"] = float(np.max(np.abs(xb[ctrl])) / final_amp - 1) if final_amp > 0 else math.nan
    names = {"front": ("u_f", "suspension_deflection_f", "suspension_rate_f", "tire_force_f"),
             "rear": ("u_r", "suspension_deflection_r", "suspension_rate_r", "tire_force_r")}
    span = float(tc[-1] - tc[0]) if tc.size > 1 else math.nan
    for key in ("force_rms_n", "force_peak_n", "sws_peak_m", "sws_rms_m", "power_paper_eq14_w", "power_eq14_velocity_w",
                "mechanical_power_mean_w", "mechanical_power_positive_mean_w", "energy_j", "chattering_index_n2",
                "dynamic_tire_load_rms", "liftoff_fraction", "saturation_fraction", "saturation_time_s",
                "max_jounce_stop_force_n", "max_rebound_stop_force_n", "jounce_stop_fraction",
                "rebound_stop_fraction", "steady_force_n", "steady_force_fraction"):
        out[key] = {}
    static = None
    if nominal is not None:
        st = nominal.static
        static = {"front": st.tire_force_f, "rear": st.tire_force_r}
    for side, (uname, sname, rname, nname) in names.items():
        u = run.output(uname)[ctrl]
        sws = run.output(sname)[ctrl]
        rate = run.output(rname)[ctrl]
        N = run.output(nname)[ctrl]
        pm = u * rate
        out["force_rms_n"][side] = float(np.sqrt(np.mean(u**2)))
        out["force_peak_n"][side] = float(np.max(np.abs(u)))
        out["sws_peak_m"][side] = float(np.max(np.abs(sws)))
        out["sws_rms_m"][side] = float(np.sqrt(np.mean(sws**2)))
        out["power_paper_eq14_w"][side] = float(np.trapezoid(u * sws, tc) / span)
        out["power_eq14_velocity_w"][side] = float(np.trapezoid(np.abs(pm), tc) / span)
        out["mechanical_power_mean_w"][side] = float(np.trapezoid(pm, tc) / span)
        out["mechanical_power_positive_mean_w"][side] = float(np.trapezoid(np.maximum(pm, 0), tc) / span)
        out["energy_j"][side] = float(np.trapezoid(np.abs(pm), tc))
        out["chattering_index_n2"][side] = chattering_index(u, dt, cutoff_hz)
        out["liftoff_fraction"][side] = float(np.mean(N <= 0))
        # invasiveness: the largest force over the last forcing period, alone and against the peak
        last = float(np.max(np.abs(u[-lag:]))) if 0 < lag <= u.size else math.nan
        out["steady_force_n"][side] = last
        out["steady_force_fraction"][side] = last / out["force_peak_n"][side] if out["force_peak_n"][side] > 0 \
            else math.nan
        for stop in ("jounce", "rebound"):  # the stop forces are 0 off the stops and without them
            fs = run.output(f"{stop}_stop_force_{side[0]}")[ctrl]
            out[f"max_{stop}_stop_force_n"][side] = float(np.max(fs))
            out[f"{stop}_stop_fraction"][side] = float(np.mean(fs > 0))
        fmax = run.config.control.force_limit
        sat = np.abs(run.output("u_cmd_" + side[0])[ctrl]) > fmax if fmax > 0 else np.zeros(u.shape, bool)
        out["saturation_fraction"][side] = float(np.mean(sat))
        out["saturation_time_s"][side] = float(np.sum(sat) * dt)
        if static is not None:
            out["dynamic_tire_load_rms"][side] = float(np.sqrt(np.mean((N - static[side]) ** 2)) / static[side])
    out["chatter_cutoff_hz"] = cutoff_hz
    out["iso2631_wk_rms_m_s2"] = wk_weighted_rms(run.output("body_acceleration")[ctrl], dt)
    # chaos: stroboscopic samples of the last quarter of the controlled periods
    conv, last = strobe_converged(run.strobe_y[run.strobe_t >= run.t_on - 1e-12, :8], tol)
    if last is not None:
        out["strobe_increment_last_m"] = last
    conv = conv and run.success
    out["strobe_converged"] = conv
    if "gain_bound_eq13" in registry.controller(run.controller).metrics and nominal is not None and run.success:
        out["gain_bound_eq13"] = gain_bound(run, nominal)
    lle = run.metrics.get("largest_lyapunov_exponent") if run.metrics else None
    out["largest_lyapunov_exponent"] = lle
    out["chaos_removed"] = chaos_removed(conv, lle)
    out["settled"] = bool(math.isfinite(out["settling_time_s"]))
    # the controlled motion's validity over the controlled stretch (ridechaos.validity)
    from .validity import check

    last = {"theta": float(np.max(np.abs(y[ctrl, 1])))}
    for nm in ("suspension_deflection_f", "suspension_deflection_r", "tire_force_f", "tire_force_r",
               "jounce_stop_force_f", "jounce_stop_force_r", "rebound_stop_force_f", "rebound_stop_force_r"):
        last[nm] = float(np.max(np.abs(run.output(nm)[ctrl])))
    flags = check(run.config, last, out["liftoff_fraction"]) if run.success else []
    out["validity_flags"] = sorted({f.name for f in flags})
    out["validity_messages"] = [f.message for f in flags]
    return explain_undefined(out)


#: Why a control metric can be undefined (NaN, null in JSON), by key.
UNDEFINED_REASONS = {
    "settling_time_s": "the period error |x_b(t) - x_b(t - T)| does not stay below control.settle_tolerance "
                       "before the run ends (settled = false)",
    "settling_time_orbit_s": "x_b does not stay within control.settle_tolerance of the last period's orbit",
    "overshoot": "the final orbit has zero amplitude",
    "largest_lyapunov_exponent": "not computed (ridechaos control --lle), or the run failed",
    "iso2631_wk_rms_m_s2": "fewer than 2 controlled samples",
    "chattering_index_n2": "fewer than 2 controlled samples",
    "ogy_waiting_periods": "the OGY control was off at the end of the run",
    "steady_force_fraction": "no force at all after the switch-on (passive)",
}


def explain_undefined(metrics: dict) -> dict:
    """``metrics`` with ``undefined``: every NaN or None value's key path (``a.b``) and why it is undefined,
    so that no missing value is silent.  A failed run (``success`` false) explains them all."""
    undefined = {}

    def walk(d, prefix):
        for k, v in d.items():
            path = f"{prefix}{k}"
            if isinstance(v, dict):
                walk(v, path + ".")
            elif v is None or (isinstance(v, float) and not math.isfinite(v)):
                top = path.split(".")[0]
                if not metrics.get("success", True):
                    undefined[path] = f"the run failed: {metrics.get('status', '')}"
                else:
                    undefined[path] = UNDEFINED_REASONS.get(top, UNDEFINED_REASONS.get(k, "too few samples"))

    walk({k: v for k, v in metrics.items() if k != "undefined"}, "")
    return metrics | {"undefined": undefined}


def gain_bound(run, nominal) -> dict:
    """The switching-gain bound of the paper's eq. (13) along a sliding-mode run, per channel (heave, pitch):

        K_13(t) = (g_M / g_m - 1) |a_1 e + a_2 e' + a_3 M (f^ - f^~)| + a_3 (F + F~) + a_3 g_M |a~_s| + eta,

    with g_M / g_m = (1 + d) / (1 - d) for the relative mass/inertia uncertainty d, F the model-error bound
    (``control.model_error_*``, the same now and one period ago), a~_s the smooth part of the commanded
    body acceleration one period ago (its switching part is cancelled by the law) and eta
    ``control.reaching_margin``.  Returns, per channel, the largest K_13 after the switch-on, its 95th
    percentile, the gain used (max) and the fraction of samples where the gain used meets the bound.
    """
    from .models.halfcar import P_J, P_LF, P_LR, P_MB

    c = run.config.control
    d = c.uncertainty
    gM, gm = 1 / (1 - d), 1 / (1 + d)
    p = nominal.p
    t, y = run.t, run.y
    dt = float(t[1] - t[0])
    lag = int(round(run.T / dt))
    k = np.nonzero(t >= run.t_on - 1e-12)[0]
    k = k[k >= lag]
    alphas = ((c.alpha1_heave, c.alpha2_heave, c.alpha3_heave), (c.alpha1_pitch, c.alpha2_pitch, c.alpha3_pitch))
    F = (c.model_error_heave, c.model_error_pitch)
    uf, ur = run.output("u_f"), run.output("u_r")
    acc = np.stack([(uf + ur) / p[P_MB], (-uf * p[P_LF] + ur * p[P_LR]) * np.cos(y[:, 1]) / p[P_J]], axis=1)
    sw = np.stack([run.output("switching_term_heave"), run.output("switching_term_pitch")], axis=1)
    smooth = acc + sw  # a = ... - K sign(S) / a_3: add the switching term back
    f_now = nominal.evaluate_derivatives(t[k], y[k, :8])[:, 4:6]
    f_del = nominal.evaluate_derivatives(t[k] - run.T, y[k - lag, :8])[:, 4:6]
    out = {}
    for ch, name in enumerate(("heave", "pitch")):
        a1, a2, a3 = alphas[ch]
        e = y[k, ch] - y[k - lag, ch]
        ed = y[k, ch + 4] - y[k - lag, ch + 4]
        bound = ((gM / gm - 1) * np.abs(a1 * e + a2 * ed + a3 * c.model_terms * (f_del[:, ch] - f_now[:, ch]))
                 + a3 * 2 * F[ch] + a3 * gM * np.abs(smooth[k - lag, ch]) + c.reaching_margin)
        gain = run.output(f"switching_gain_{name}")[k]
        out[name] = {"bound_max": float(bound.max()), "bound_p95": float(np.percentile(bound, 95)),
                     "gain_max": float(gain.max()), "satisfied_fraction": float(np.mean(gain >= bound))}
    return out


# ------------------------------------------------------------------------------------------------------------
# Ride metrics (ISO 2631-1:1997; issue 22)
# ------------------------------------------------------------------------------------------------------------

__all__ += ["WE", "ROTATION_FACTORS_M_PER_RAD", "K_PITCH_M_PER_RAD", "K_SEAT_Z", "CREST_FACTOR_LIMIT", "MTVV_TAU_S",
            "MTVV_RATIO_LIMIT", "VDV_RATIO_LIMIT", "MIN_WEIGHTING_RATE_HZ", "COMFORT_BANDS",
            "annex_a_transfer_function", "iso2631_we", "we_weighted_rms", "iso2631_weighting_sos", "iso2631_weighted",
            "vdv", "crest_factor", "running_rms", "mtvv", "vibration_evaluation", "vibration_total_value",
            "comfort_reaction", "comfort_reactions", "dynamic_load_coefficient", "low_load_fraction",
            "suspension_travel", "ride_metrics"]

#: ISO 2631-1:1997 Annex A, Table A.2, weighting We (rotational vibration, seated): band limits f1, f2 [Hz] and
#: the acceleration-velocity transition f3 = f4 [Hz], Q4; no upward step.  With these |We| reproduces all 30
#: factors of the standard's Table 4 (0.1-80 Hz, e.g. 0.880 at 1 Hz, 0.512 at 2 Hz, 0.125 at 8 Hz) to the
#: digits given (tests/test_ride_metrics.py); the same parameters are BS 6841's We.
WE = dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, q4=0.63)
#: ISO 2631-1:1997 clause 8.2 (comfort, seated persons): axis multiplying factors k [m/rad] for rotational
#: vibration on the supporting seat surface, weighted with We: roll r_x 0.63, pitch r_y 0.40, yaw r_z 0.20.
ROTATION_FACTORS_M_PER_RAD = {"roll": 0.63, "pitch": 0.40, "yaw": 0.20}
K_PITCH_M_PER_RAD = ROTATION_FACTORS_M_PER_RAD["pitch"]
#: ISO 2631-1:1997 clause 8.2: multiplying factor of vertical (z, Wk) vibration on the seat surface [-].
K_SEAT_Z = 1.0
#: ISO 2631-1:1997 clause 6.2.1: above this crest factor the basic (r.m.s.) method may underestimate the effect.
CREST_FACTOR_LIMIT = 9.0
#: ISO 2631-1:1997 clause 6.3.1: integration time tau [s] of the running r.m.s. (MTVV).
MTVV_TAU_S = 1.0
#: ISO 2631-1:1997 clause 6.3.3: MTVV / a_w and VDV / (a_w T^(1/4)) above which additional methods matter.
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75
#: Lowest sample rate [Hz] accepted by the time-domain weighting: above twice the band limit f2 = 100 Hz
#: (Annex A) so that the whole weighting band to 80 Hz lies below the Nyquist frequency.
MIN_WEIGHTING_RATE_HZ = 200.0
#: The time-domain weighting runs at the sample rate times m = ceil(this / rate) (polyphase interpolation).
WEIGHTING_INTERNAL_RATE_HZ = 4000.0
#: ISO 2631-1:1997 Annex C.2.3 (comfort reactions in public transport): (from, to) [m/s^2] and reaction.
#: The standard's ranges overlap; see :func:`comfort_reaction` for the rule used.
COMFORT_BANDS = ((0.0, 0.315, "not uncomfortable"), (0.315, 0.63, "a little uncomfortable"),
                 (0.5, 1.0, "fairly uncomfortable"), (0.8, 1.6, "uncomfortable"), (1.25, 2.5, "very uncomfortable"),
                 (2.0, math.inf, "extremely uncomfortable"))
_WEIGHTINGS = {"k": WK, "e": WE}


def annex_a_transfer_function(params: dict) -> tuple[np.ndarray, np.ndarray]:
    """Analog transfer function W(s) = H_h H_l H_t H_s of an ISO 2631-1:1997 Annex A weighting (clause A.2), as
    numerator and denominator polynomials in s [rad/s] (descending powers), from its Table A.2 parameters
    (``WK``, ``WE``: frequencies [Hz], Q's [-]); the factors as in :func:`iso2631_wk`.  H_t is left out
    without ``f4``, its numerator (1 + s/w3) without ``f3`` (f3 = infinity), H_s without ``f5``."""
    w = {k: 2 * math.pi * v for k, v in params.items() if k.startswith("f")}
    r2 = math.sqrt(2.0)
    b = np.polymul([1.0, 0.0, 0.0], [w["f2"] ** 2])  # high pass s^2 / (..), low pass w2^2 / (..)
    a = np.polymul([1.0, w["f1"] * r2, w["f1"] ** 2], [1.0, w["f2"] * r2, w["f2"] ** 2])
    if "f4" in w:  # acceleration-velocity transition
        b = np.polymul(b, [1.0 / w["f3"], 1.0] if "f3" in w else [1.0])
        a = np.polymul(a, [1.0 / w["f4"] ** 2, 1.0 / (w["f4"] * params["q4"]), 1.0])
    if "f5" in w:  # upward step
        b = np.polymul(b, [1.0, w["f5"] / params["q5"], w["f5"] ** 2])
        a = np.polymul(a, [1.0, w["f6"] / params["q6"], w["f6"] ** 2])
    return np.asarray(b, float), np.asarray(a, float)


def iso2631_we(f: np.ndarray) -> np.ndarray:
    """Complex frequency response of the ISO 2631-1:1997 We weighting (Annex A, Table A.2; rotational
    acceleration [rad/s^2]) at frequencies f [Hz]: H_h H_l H_t with f1 = 0.4, f2 = 100, f3 = f4 = 1 Hz,
    Q4 = 0.63 (:data:`WE`): flat below ~1 Hz, proportional to 1/f (angular velocity) above."""
    from scipy.signal import freqs

    f = np.asarray(f, dtype=float)
    _, h = freqs(*annex_a_transfer_function(WE), worN=2 * math.pi * np.atleast_1d(f).ravel())
    return h.reshape(f.shape)


def _fd_weighted_rms(acc: np.ndarray, dt: float, response) -> float:
    a = np.asarray(acc, dtype=float) - np.mean(acc)
    n = a.size
    if n < 2:
        return math.nan
    A = np.fft.rfft(a)
    W = np.abs(response(np.fft.rfftfreq(n, dt)))
    W[0] = 0.0
    p = np.abs(A * W) ** 2
    p[1:-1 if n % 2 == 0 else None] *= 2
    return float(math.sqrt(p.sum() / n**2))


def we_weighted_rms(pitch_acc: np.ndarray, dt: float) -> float:
    """RMS [rad/s^2] of the We-weighted angular acceleration (ISO 2631-1:1997 clause 6.1 with Annex A We),
    weighting applied in the frequency domain (magnitude, whole record, mean removed), as :func:`wk_weighted_rms`;
    NaN for fewer than 2 samples."""
    return _fd_weighted_rms(pitch_acc, dt, iso2631_we)


def iso2631_weighting_sos(params: dict, fs: float) -> np.ndarray:
    """Digital second-order sections of an Annex A weighting at sample rate fs [Hz] > 2 f2: the bilinear
    transform (scipy.signal.bilinear_zpk) of :func:`annex_a_transfer_function` with every Table A.2 frequency
    pre-warped, f -> (fs / pi) tan(pi f / fs), so that each corner lands on its analog frequency."""
    from scipy.signal import bilinear_zpk, tf2zpk, zpk2sos

    if not fs > 2 * params["f2"]:
        raise ValueError(f"sample rate {fs:g} Hz: the weighting needs more than 2 f2 = {2 * params['f2']:g} Hz")
    warped = {k: (fs / math.pi * math.tan(math.pi * v / fs) if k.startswith("f") else v) for k, v in params.items()}
    z, p, k = tf2zpk(*annex_a_transfer_function(warped))
    return zpk2sos(*bilinear_zpk(z, p, k, fs))


def iso2631_weighted(acc: np.ndarray, dt: float, weighting: str = "k") -> np.ndarray:
    """Frequency-weighted time history a_w(t) (ISO 2631-1:1997 clause 6.4, Annex A): the causal weighting filter
    ``weighting`` ("k" = Wk [m/s^2], "e" = We [rad/s^2]) applied from rest at the first sample.

    The series (dt [s], rate 1/dt >= :data:`MIN_WEIGHTING_RATE_HZ`) is interpolated by an integer m (scipy.signal
    resample_poly, m = ceil(4 kHz * dt)), filtered by :func:`iso2631_weighting_sos` at m / dt and taken back at
    the original samples.  Magnitude within 0.3 % of the analog Annex A response over 0.5-80 Hz for rates of
    200 Hz and up (tests/test_ride_metrics.py); phase as the analog filter's (the peak and fourth-power
    measures depend on it).  The start-up transient (the 0.4 Hz high pass: ~exp(-1.78 t / s)) dies out within
    ~8 s: leave it outside the evaluated window."""
    from scipy.signal import resample_poly, sosfilt

    fs = 1.0 / dt
    if fs < MIN_WEIGHTING_RATE_HZ * (1 - 1e-9):
        raise ValueError(f"sample rate {fs:g} Hz is below {MIN_WEIGHTING_RATE_HZ:g} Hz, too low for the ISO 2631-1 "
                         "weighting (band to 80 Hz, band limit f2 = 100 Hz)")
    a = np.asarray(acc, dtype=float)
    m = max(1, math.ceil(WEIGHTING_INTERNAL_RATE_HZ / fs - 1e-9))
    x = resample_poly(a, m, 1) if m > 1 else a
    return sosfilt(iso2631_weighting_sos(_WEIGHTINGS[weighting], m * fs), x)[::m][: a.size]


def vdv(a_weighted: np.ndarray, dt: float) -> float:
    """Fourth-power vibration dose value VDV = (int a_w(t)^4 dt)^(1/4) [m/s^1.75, or rad/s^1.75 for We] over the
    whole series (ISO 2631-1:1997 clause 6.3.2), rectangle rule sum(a_w^4) dt.  For a weighted sine of peak A
    over a whole number of periods T: VDV = A (3 T / 8)^(1/4) (the mean of sin^4 is 3/8)."""
    a = np.asarray(a_weighted, dtype=float)
    return float((np.sum(a**4) * dt) ** 0.25)


def crest_factor(a_weighted: np.ndarray) -> float:
    """Crest factor max|a_w| / a_w,rms [-] of a weighted series (ISO 2631-1:1997 clause 6.2.1; sqrt 2 for a
    sine); NaN when the r.m.s. is zero or the series empty."""
    a = np.asarray(a_weighted, dtype=float)
    if a.size == 0:
        return math.nan
    rms = float(np.sqrt(np.mean(a**2)))
    return float(np.max(np.abs(a)) / rms) if rms > 0 else math.nan


def running_rms(a_weighted: np.ndarray, dt: float, tau: float = MTVV_TAU_S) -> np.ndarray:
    """Running r.m.s. with linear integration (ISO 2631-1:1997 clause 6.3.1),
    a_w(t0) = ((1/tau) int_{t0 - tau}^{t0} a_w(t)^2 dt)^(1/2), over every window of m = round(tau / dt) samples
    inside the series (t0 from the m-th sample on; empty when the series is shorter)."""
    a2 = np.asarray(a_weighted, dtype=float) ** 2
    m = max(1, int(round(tau / dt)))
    if a2.size < m:
        return np.empty(0)
    c = np.concatenate(([0.0], np.cumsum(a2)))
    return np.sqrt(np.maximum(c[m:] - c[:-m], 0.0) / m)


def mtvv(a_weighted: np.ndarray, dt: float, tau: float = MTVV_TAU_S) -> float:
    """Maximum transient vibration value MTVV = max_t0 a_w(t0) of the running r.m.s. (:func:`running_rms`,
    tau = 1 s; ISO 2631-1:1997 clause 6.3.1); NaN for a series shorter than tau."""
    r = running_rms(a_weighted, dt, tau)
    return float(r.max()) if r.size else math.nan


def vibration_evaluation(a_weighted: np.ndarray, dt: float, tau: float = MTVV_TAU_S) -> dict:
    """The ISO 2631-1:1997 clause 6 figures of one weighted series (units of a_w, s):

    rms (6.1), peak = max|a_w|, crest_factor (6.2.1), vdv (6.3.2), mtvv (6.3.1), mtvv_ratio = MTVV / a_w and
    vdv_ratio = VDV / (a_w T^(1/4)) with T the duration (6.3.3), vdv_required: crest factor above 9, where the
    basic r.m.s. method may underestimate and VDV or MTVV must be reported (6.2.1, 6.3), ratio_limits_exceeded:
    MTVV / a_w > 1.5 or VDV / (a_w T^(1/4)) > 1.75 (6.3.3).  Undefined ratios (zero r.m.s.) are NaN."""
    a = np.asarray(a_weighted, dtype=float)
    rms = float(np.sqrt(np.mean(a**2))) if a.size else math.nan
    T = a.size * dt
    cf, v, mt = crest_factor(a), vdv(a, dt), mtvv(a, dt, tau)
    mr = mt / rms if rms > 0 else math.nan
    vr = v / (rms * T**0.25) if rms > 0 else math.nan
    return {"rms": rms, "peak": float(np.max(np.abs(a))) if a.size else math.nan, "crest_factor": cf, "vdv": v,
            "mtvv": mt, "mtvv_ratio": mr, "vdv_ratio": vr, "vdv_required": bool(cf > CREST_FACTOR_LIMIT),
            "ratio_limits_exceeded": bool(mr > MTVV_RATIO_LIMIT or vr > VDV_RATIO_LIMIT)}


def vibration_total_value(components) -> float:
    """Vibration total value a_v = (sum_j (k_j a_wj)^2)^(1/2) [m/s^2] (ISO 2631-1:1997 clause 6.5, with the
    comfort multiplying factors of clause 8.2) of (k_j, a_wj) pairs: translational a_w [m/s^2] with k [-],
    rotational a_w [rad/s^2] with k [m/rad] (:data:`ROTATION_FACTORS_M_PER_RAD`)."""
    return float(math.sqrt(sum((k * a) ** 2 for k, a in components)))


def _check_magnitude(a_w: float) -> float:
    a = float(a_w)
    if not (a >= 0 and math.isfinite(a)):
        raise ValueError(f"a_w = {a_w!r}: a weighted r.m.s. is finite and >= 0")
    return a


def comfort_reaction(a_w: float) -> str:
    """Likely reaction to an (overall) vibration total value a_w [m/s^2] in public transport, ISO 2631-1:1997
    Annex C.2.3: < 0.315 not uncomfortable; 0.315-0.63 a little; 0.5-1 fairly; 0.8-1.6 uncomfortable; 1.25-2.5
    very; > 2 extremely uncomfortable.  The ranges overlap; rule used: each band runs from its lower bound
    (included) to the next band's lower bound (excluded), i.e. the most severe band containing a_w
    (0.315 -> a little, 0.5 -> fairly, 0.8 -> uncomfortable, 1.25 -> very, 2.0 -> extremely).
    :func:`comfort_reactions` gives every band that contains a_w."""
    a = _check_magnitude(a_w)
    return [label for lo, _, label in COMFORT_BANDS if a >= lo][-1]


def comfort_reactions(a_w: float) -> list[str]:
    """Every ISO 2631-1:1997 Annex C.2.3 band containing a_w [m/s^2], each band half-open [from, to) (so
    0.63 is 'fairly uncomfortable' only); one or two labels, the last that of :func:`comfort_reaction`."""
    a = _check_magnitude(a_w)
    return [label for lo, hi, label in COMFORT_BANDS if lo <= a < hi]


def dynamic_load_coefficient(N: np.ndarray, static: float) -> float:
    """Dynamic load coefficient DLC = RMS(N - N_static) / N_static [-] of a tire contact force N [N] (Sweatman
    1983, ARRB Special Report 27; Cole & Cebon 1996, Proc. IMechE D 210; Cebon 1999, Handbook of
    Vehicle-Road Interaction): D / (sqrt 2 N_static) for N = N_static + D sin(w t) over whole periods."""
    if not static > 0:
        raise ValueError(f"static tire load {static!r} N: must be > 0")
    n = np.asarray(N, dtype=float)
    return float(np.sqrt(np.mean((n - static) ** 2)) / static)


def low_load_fraction(N: np.ndarray, static: float, min_load_fraction: float = 0.0) -> float:
    """Fraction of samples [-] with the tire force at or below min_load_fraction * N_static (road holding).
    With 0 it is the lift-off fraction (the model's unilateral tire force is 0 in the air).  For
    N = N_0 + D sin(w t) over whole periods and a threshold N_0 - c D, 0 <= c <= 1, it is
    1/2 - asin(c) / pi (sin(w t) < -c on that part of each period)."""
    if not static > 0:
        raise ValueError(f"static tire load {static!r} N: must be > 0")
    return float(np.mean(np.asarray(N, dtype=float) <= min_load_fraction * static))


def suspension_travel(deflection: np.ndarray, available: float | None = None) -> dict:
    """RMS and peak |deflection| [m] of a suspension deflection measured from static (the model's
    ``suspension_deflection_*``), and both over the available travel ``available`` [m] when given."""
    d = np.asarray(deflection, dtype=float)
    out = {"rms_m": float(np.sqrt(np.mean(d**2))), "peak_m": float(np.max(np.abs(d)))}
    if available is not None:
        if not available > 0:
            raise ValueError(f"available travel {available!r} m: must be > 0")
        out |= {"rms_fraction": out["rms_m"] / available, "peak_fraction": out["peak_m"] / available}
    return out


def _series(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size != n:
        raise ConfigError(f"ride_metrics.{name}: shape {a.shape}, expected ({n},) like t")
    bad = int(np.count_nonzero(~np.isfinite(a)))
    if bad:
        raise ConfigError(f"ride_metrics.{name}: {bad} non-finite value(s)")
    return a


def _pair(name: str, v):
    if v is None:
        return None, None
    f, r = (v, v) if np.isscalar(v) else tuple(v)
    for x in (f, r):
        if not (x is not None and float(x) > 0 and math.isfinite(float(x))):
            raise ConfigError(f"ride_metrics.{name}: {v!r}, expected a length > 0 [m] or a (front, rear) pair")
    return float(f), float(r)


def ride_metrics(t, *, heave_acc, pitch_acc=None, seat_acc=None, tire_force_f=None, tire_force_r=None,
                 static_tire_f=None, static_tire_r=None, deflection_f=None, deflection_r=None,
                 travel_available=None, window=None, min_load_fraction=0.0) -> dict:
    """Ride quality, road holding and travel figures of one run (issue 22), a flat JSON-able dict.

    Inputs: times t [s], uniformly sampled at 1/dt >= 200 Hz; body heave (vertical) acceleration [m/s^2]; optional
    pitch angular acceleration [rad/s^2], seat vertical acceleration [m/s^2], tire contact forces [N] with their
    static loads [N], suspension deflections from static [m], available travel [m] (one value or (front, rear));
    ``window`` (t0, t1) [s]: the figures use the samples t0 <= t <= t1 (default: all; at least 1 s, the MTVV
    time); the weighting filters run over the whole series first (their start-up transient belongs before t0).
    ``min_load_fraction``: the low-load threshold as a fraction of the static load (0: lift-off).

    Keys (missing inputs give missing keys).  Per acceleration channel c = heave, seat (units u = m_s2,
    Wk) and pitch (u = rad_s2, We), ISO 2631-1:1997 clause 6 (:func:`vibration_evaluation`): ``a_w_c_u``
    (weighted r.m.s.), ``peak_w_c_u``, ``crest_factor_c``, ``vdv_c_m_s1_75`` (``vdv_pitch_rad_s1_75``),
    ``mtvv_c_u``, ``mtvv_ratio_c``, ``vdv_ratio_c``.  Overall: ``vdv_required`` (a crest factor above 9),
    ``ratio_limits_exceeded`` (6.3.3), ``a_v_m_s2`` = ((k_z a_wz)^2 + (0.4 m/rad a_w,pitch)^2)^(1/2) with z the
    seat if given, else the heave (``a_v_vertical``), ``comfort_reaction`` and ``comfort_reactions`` of a_v
    (Annex C.2.3).  Per tire s = front, rear: ``dlc_s``, ``low_load_fraction_s``, ``min_load_s_n`` (and
    ``min_load_fraction``).  Per suspension: ``travel_rms_s_m``, ``travel_peak_s_m``, with ``travel_available``
    also ``travel_available_s_m``, ``travel_rms_fraction_s``, ``travel_peak_fraction_s``.  And
    ``sample_rate_hz``, ``window_s`` (first and last sample used), ``duration_s`` (samples x dt), ``n_samples``,
    ``weighting_lead_s``: the record before the window, the filters' run-in (with less than ~8 s their start-up
    transient is in the figures: up to ~50 % on the peaks of a ~1 Hz sine).  An undefined figure (the crest
    factor of a zero signal) is None and ``undefined`` names it.  Bad input raises a one-line
    :class:`~ridechaos.config.ConfigError` naming the argument.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise ConfigError(f"ride_metrics.t: {t.size} sample(s); need a finite 1-D series of at least 2 times")
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if not dt > 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ConfigError(f"ride_metrics.t: not uniformly sampled (steps {steps.min():.6g} to {steps.max():.6g} s);"
                          " resample it first")
    fs = 1.0 / dt
    if fs < MIN_WEIGHTING_RATE_HZ * (1 - 1e-9):
        raise ConfigError(f"ride_metrics.t: sample rate {fs:.6g} Hz is below {MIN_WEIGHTING_RATE_HZ:g} Hz, too low "
                          "for the ISO 2631-1 weightings (band to 80 Hz, band limit f2 = 100 Hz)")
    if not 0 <= min_load_fraction < 1:
        raise ConfigError(f"ride_metrics.min_load_fraction: {min_load_fraction!r}, expected 0 <= value < 1")
    n = t.size
    if window is None:
        sel = np.ones(n, bool)
    else:
        t0, t1 = (float(w) for w in window)
        if not t0 < t1:
            raise ConfigError(f"ride_metrics.window: ({t0:g}, {t1:g}) s, expected t0 < t1")
        eps = 1e-6 * dt
        sel = (t >= t0 - eps) & (t <= t1 + eps)
    m = int(np.count_nonzero(sel))
    if m * dt < MTVV_TAU_S * (1 - 1e-9):
        raise ConfigError(f"ride_metrics.window: {m} sample(s) = {m * dt:.6g} s, too short: at least "
                          f"{MTVV_TAU_S:g} s (the MTVV integration time) needed")
    tw = t[sel]
    out = {"sample_rate_hz": fs, "window_s": [float(tw[0]), float(tw[-1])], "duration_s": m * dt, "n_samples": m,
           "weighting_lead_s": float(tw[0] - t[0])}
    series = {"heave": (heave_acc, "k", "m_s2"), "seat": (seat_acc, "k", "m_s2"), "pitch": (pitch_acc, "e", "rad_s2")}
    evals = {}
    for ch, (x, w, u) in series.items():
        if x is None:
            continue
        ev = vibration_evaluation(iso2631_weighted(_series(f"{ch}_acc", x, n), dt, w)[sel], dt)
        evals[ch] = ev
        ud = u.replace("_s2", "_s1_75")
        out |= {f"a_w_{ch}_{u}": ev["rms"], f"peak_w_{ch}_{u}": ev["peak"], f"crest_factor_{ch}": ev["crest_factor"],
                f"vdv_{ch}_{ud}": ev["vdv"], f"mtvv_{ch}_{u}": ev["mtvv"], f"mtvv_ratio_{ch}": ev["mtvv_ratio"],
                f"vdv_ratio_{ch}": ev["vdv_ratio"]}
    out["vdv_required"] = any(ev["vdv_required"] for ev in evals.values())
    out["ratio_limits_exceeded"] = any(ev["ratio_limits_exceeded"] for ev in evals.values())
    vert = "seat" if "seat" in evals else "heave"
    comps = [(K_SEAT_Z, evals[vert]["rms"])]
    if "pitch" in evals:
        comps.append((K_PITCH_M_PER_RAD, evals["pitch"]["rms"]))
    av = vibration_total_value(comps)
    out |= {"a_v_m_s2": av, "a_v_vertical": vert, "comfort_reaction": comfort_reaction(av),
            "comfort_reactions": comfort_reactions(av)}
    if tire_force_f is not None or tire_force_r is not None:
        out["min_load_fraction"] = float(min_load_fraction)
    for side, N, st in (("front", tire_force_f, static_tire_f), ("rear", tire_force_r, static_tire_r)):
        if N is None:
            continue
        key = f"static_tire_{side[0]}"
        if st is None or not (float(st) > 0 and math.isfinite(float(st))):
            raise ConfigError(f"ride_metrics.{key}: {st!r}; tire_force_{side[0]} needs its static load > 0 [N]")
        Nw = _series(f"tire_force_{side[0]}", N, n)[sel]
        out |= {f"dlc_{side}": dynamic_load_coefficient(Nw, float(st)),
                f"low_load_fraction_{side}": low_load_fraction(Nw, float(st), min_load_fraction),
                f"min_load_{side}_n": min_load_fraction * float(st)}
    avail = dict(zip(("front", "rear"), _pair("travel_available", travel_available)))
    for side, d in (("front", deflection_f), ("rear", deflection_r)):
        if d is None:
            continue
        tr = suspension_travel(_series(f"deflection_{side[0]}", d, n)[sel], avail[side])
        out |= {f"travel_rms_{side}_m": tr["rms_m"], f"travel_peak_{side}_m": tr["peak_m"]}
        if avail[side] is not None:
            out |= {f"travel_available_{side}_m": avail[side], f"travel_rms_fraction_{side}": tr["rms_fraction"],
                    f"travel_peak_fraction_{side}": tr["peak_fraction"]}
    undefined = {}
    for k, v in out.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
            undefined[k] = "zero weighted r.m.s. (no vibration in the window)"
    if undefined:
        out["undefined"] = undefined
    return out

"""'Paper vs ridechaos': one row per claim of the paper, its value, ours and a verdict.

:func:`derive` computes the comparisons (ratios, percentages, matches) from the stage summaries and stores
them in ``summary["derived"]``, so the report's every number stays a value of ``summary.json``;
:func:`claims` builds the rows from that.  Verdicts: ``reproduced``, ``partly``, ``differs`` (with the
reason) or ``not comparable`` (the paper compares with other papers' controllers, which are not here).
"""

from __future__ import annotations

import math

from .format import value

__all__ = ["claims", "derive", "finished_stages"]

#: Relative tolerance for "reproduced" natural frequencies: the paper prints 4 decimals.
FREQ_TOL_HZ = 5e-5
#: A paper eigenvalue is matched by one of ours within this relative distance.
EIG_RTOL = 0.05
#: Eq. (14) power: "reproduced" within this factor of the paper's value.
POWER_RTOL = 0.2
#: "No overshoot": the overshoot metric at most this.
OVERSHOOT_MAX = 0.05
#: The fuzzy law removes chattering: at least this ratio of chattering indices (issue 5's criterion).
CHATTER_RATIO = 10.0
#: The non-invasive variant of the paper's law (issue 21), compared beside it.
VARIANT = "fuzzy-sliding-ni"
#: Non-invasive: the force over the last forcing period at most this fraction of its peak.
STEADY_FORCE_MAX = 0.01
#: With stops, a jump counts when the up and down branches of max |x_b| differ by at least this fraction of
#: the largest max |x_b| in 3-5 Hz (the sweep's detector also reports sub-millimetre steps between branches
#: that coincide; docs/paper-notes.md).
JUMP_MIN_FRACTION = 0.1


def finished_stages(s: dict) -> dict:
    """The stage summaries of ``s`` without the failed stages (whose summary is only ``success`` false and the
    error ``message``): the report flags those in its stage table and draws nothing from them."""
    return {k: v for k, v in s.get("stages", {}).items()
            if not (isinstance(v, dict) and set(v) == {"success", "message"} and v["success"] is False)}


def _get(s, *path):
    node = s
    for p in path:
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _pct(new, old):
    if new is None or old is None or not (isinstance(new, (int, float)) and isinstance(old, (int, float))):
        return None
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return None
    return 100.0 * (old - new) / old


def derive(s: dict) -> dict:
    """The comparisons of the claims, from the stage summaries."""
    st = finished_stages(s)
    d = {}
    m = st.get("modes")
    if m:
        diffs = [abs(a - b) for a, b in zip(m["natural_frequencies_hz"], m["paper_hz"])]
        d["frequency_max_abs_diff_hz"] = max(diffs)
    sw = st.get("sweep")
    if sw:
        inside = [j for j in sw.get("jumps", []) if j["f_high_hz"] >= 3.0 and j["f_low_hz"] <= 5.0]
        d["jumps_in_3_5_hz"] = len(inside)
        if inside:
            widest = max(inside, key=lambda j: j["f_high_hz"] - j["f_low_hz"])
            d["widest_jump_3_5_hz"] = [widest["f_low_hz"], widest["f_high_hz"]]
            d["widest_jump_flagged"] = bool(widest["flagged_nonphysical"])
    sc = st.get("lyapunov_scan")
    if sc and sc.get("frequencies_hz"):
        from .stages import CHAOTIC_FREQUENCY_HZ

        f = sc["frequencies_hz"]
        i = min(range(len(f)), key=lambda k: abs(f[k] - CHAOTIC_FREQUENCY_HZ))
        d["chaotic_point_regime"] = sc["regime"][i]
    ss = st.get("stops_sweep")
    if ss:
        gap, top = ss.get("largest_up_down_gap_x_b_m"), ss.get("max_abs_x_b_m")
        d["stops_jump"] = bool(ss.get("jumps_in_band") and gap is not None and top
                               and gap >= JUMP_MIN_FRACTION * top)
        d["stops_jump_flagged"] = any(j["flagged_nonphysical"] for j in ss.get("jumps_in_band", []))
        d["stops_gap_fraction"] = gap / top if gap is not None and top else None
        d["stops_band_verdict"] = ss.get("band_verdict")
    ctl = _get(st, "control", "controllers")
    if ctl and "fuzzy-sliding-delayed" in ctl and "sliding-delayed" in ctl:
        fz, sg = ctl["fuzzy-sliding-delayed"], ctl["sliding-delayed"]
        d["settling_reduction_pct_vs_sign"] = _pct(fz.get("settling_time_s"), sg.get("settling_time_s"))
        for side in ("front", "rear"):
            d[f"effort_reduction_pct_vs_sign_{side}"] = _pct(fz["force_rms_n"][side], sg["force_rms_n"][side])
            d[f"energy_reduction_pct_vs_sign_{side}"] = _pct(fz["energy_j"][side], sg["energy_j"][side])
            cz, cs = fz["chattering_index_n2"][side], sg["chattering_index_n2"][side]
            d[f"chattering_ratio_{side}"] = cs / cz if cz and cz > 0 else None
            ni = ctl.get(VARIANT)
            if ni:
                cn = ni["chattering_index_n2"][side]
                d[f"variant_chattering_ratio_{side}"] = cs / cn if cn and cn > 0 else None
    sr = st.get("stability_robustness")
    if sr:
        ours = [complex(*z) for v in sr["sliding_error_eigenvalues"].values() for z in v]
        matched = 0
        for re, im in sr["paper_eigenvalues"]:
            p = complex(re, im)
            if any(abs(o - p) <= EIG_RTOL * abs(p) for o in ours):
                matched += 1
        d["eigenvalues_matched"] = matched
        d["eigenvalues_paper"] = len(sr["paper_eigenvalues"])
    return d


def _v(s, path, fmt=""):
    return value(s, path, fmt)


def claims(s: dict) -> list[dict]:
    """The rows: claim, paper, ours (HTML with tagged numbers), verdict, why."""
    from .stages import PAPER_POWER_W

    st, d = finished_stages(s), s.get("derived", {})
    rows = []

    def row(claim, paper, ours, verdict, why):
        rows.append({"claim": claim, "paper": paper, "ours": ours, "verdict": verdict, "why": why})

    if "modes" in st:
        ok = d.get("frequency_max_abs_diff_hz", 1.0) <= FREQ_TOL_HZ
        row("Natural frequencies (Table 2)", "1.0750, 1.8234, 9.4976, 9.8139 Hz",
            ", ".join(_v(s, f"stages.modes.natural_frequencies_hz.{i}", ".4f") for i in range(4))
            + f' Hz (largest difference {_v(s, "derived.frequency_max_abs_diff_hz", ".1e")} Hz)',
            "reproduced" if ok else "differs", "the undamped linear modes of Table 1")
    if "sweep" in st:
        n = d.get("jumps_in_3_5_hz", 0)
        ours = (f'widest interval in 3-5 Hz: [{_v(s, "derived.widest_jump_3_5_hz.0", ".4g")}, '
                f'{_v(s, "derived.widest_jump_3_5_hz.1", ".4g")}] Hz (of {_v(s, "derived.jumps_in_3_5_hz")}); '
                f'non-physical points in it: {_v(s, "derived.widest_jump_flagged")}') if n else "none"
        flagged = d.get("widest_jump_flagged")
        row("Jump (hysteresis) in 3-5 Hz in the up/down sweeps (Fig. 2)", "a jump in 3-5 Hz", ours,
            "differs" if not n else ("partly" if flagged else "reproduced"),
            "no interval where the up and down branches differ" if not n else
            ("the jump exists, but its large branch exceeds the [validity] limits (wheel lift-off, suspension "
             "travel): the assumed cubic coefficients cannot give a valid one (docs/paper-notes.md)" if flagged else
             "with the assumed cubic suspension stiffness; its position depends on those coefficients"))
    if "lyapunov" in st:
        lo = _get(st, "lyapunov", "variational", "band", 0, 0)
        lam = _get(st, "lyapunov", "variational", "exponents", 0)
        nonphys = d.get("chaotic_point_regime") == "non-physical"
        verdict = ("differs" if lam is None or lam <= 0 else
                   "partly" if nonphys or lo is None or lo <= 0 else "reproduced")
        why = ("no positive exponent" if verdict == "differs" else
               "a positive exponent, but the chaotic motion exceeds the [validity] limits (wheel lift-off, "
               "suspension travel beyond validity.suspension_travel): labelled non-physical (docs/paper-notes.md)"
               if nonphys else "a positive estimate whose 95 % band still includes 0 (too few periods)"
               if lo is None or lo <= 0 else "the 95 % band of the exponent lies above 0")
        row("Chaos at A = 0.08 m", "chaotic responses in the sweep",
            f'largest exponent {_v(s, "stages.lyapunov.variational.exponents.0", "+.4f")} 1/s at '
            f'{_v(s, "stages.lyapunov.frequency_hz", "g")} Hz; chaotic map points '
            f'{_v(s, "stages.chaos_map.chaotic_fraction", ".0%")}; regime there: '
            f'{_v(s, "derived.chaotic_point_regime")}', verdict, why)
    if "stops_sweep" in st:
        _stops_rows(s, st, d, row)
    ctl = _get(st, "control", "controllers") or {}
    if ctl:
        fz = ctl.get("fuzzy-sliding-delayed", {})
        names = [n for n in ctl if n != "passive"]
        row("Control removes the chaos (Fuzzy SMC-Pyragas)", "chaos eliminated, stabilised",
            "; ".join(f'{n}: {_v(s, f"stages.control.controllers.{n}.chaos_removed")}' for n in names),
            "reproduced" if fz.get("chaos_removed") else "differs",
            "stroboscopic samples converge to one point after the switch-on" if fz.get("chaos_removed") else
            "the fuzzy controller did not converge within the run")
        ratio = min(d.get("chattering_ratio_front") or 0, d.get("chattering_ratio_rear") or 0)
        row("The fuzzy-tuned gain removes the chattering of the sign law", "chattering eliminated",
            f'chattering index sign / fuzzy: {_v(s, "derived.chattering_ratio_front", ".1f")}x front, '
            f'{_v(s, "derived.chattering_ratio_rear", ".1f")}x rear',
            "reproduced" if ratio >= CHATTER_RATIO else "partly",
            f"criterion: at least {CHATTER_RATIO:g}x (power of u above the cutoff), here at the default gains "
            "(K = K_max); with K_max = 0.6 it holds at equal settling time (tests/test_control.py)")
        ni = ctl.get(VARIANT)
        if ni:
            steady = _get(ni, "steady_force_fraction")
            ok = bool(ni.get("chaos_removed")) and steady is not None and all(
                (v is not None and v <= STEADY_FORCE_MAX) for v in steady.values())
            p = f"stages.control.controllers.{VARIANT}."
            q = "stages.control.controllers.fuzzy-sliding-delayed."
            row("Control removes the chaos: the non-invasive variant (fuzzy-sliding-ni)", "chaos eliminated, stabilised",
                f'chaos removed: {_v(s, p + "chaos_removed")}; force over the last period '
                f'{_v(s, p + "steady_force_n.front", ".3g")} / {_v(s, p + "steady_force_n.rear", ".3g")} N against '
                f'peaks {_v(s, p + "force_peak_n.front", ".0f")} / {_v(s, p + "force_peak_n.rear", ".0f")} N '
                f'(the paper\'s law: {_v(s, q + "steady_force_n.front", ".0f")} / '
                f'{_v(s, q + "steady_force_n.rear", ".0f")} N held)',
                "reproduced" if ok else ("partly" if ni.get("chaos_removed") else "differs"),
                f"the variant's orbit is the car's own UPO, its force vanishes (at most {STEADY_FORCE_MAX:.0%} of "
                "the peak); the paper's law settles on a nearby orbit held by a steady force (docs/paper-notes.md)")
            vr = min(d.get("variant_chattering_ratio_front") or 0, d.get("variant_chattering_ratio_rear") or 0)
            row("Chattering below the sign law: the non-invasive variant", "chattering eliminated",
                f'chattering index sign / variant: {_v(s, "derived.variant_chattering_ratio_front", ".1f")}x front, '
                f'{_v(s, "derived.variant_chattering_ratio_rear", ".1f")}x rear; settling '
                f'{_v(s, p + "settling_time_s", ".2f")} s against the sign law\'s '
                f'{_v(s, "stages.control.controllers.sliding-delayed.settling_time_s", ".2f")} s',
                "reproduced" if vr >= CHATTER_RATIO else ("partly" if vr > 1 else "differs"),
                f"criterion: at least {CHATTER_RATIO:g}x on both actuators at comparable settling time")
        ov = fz.get("overshoot")
        row("No overshoot", "responses without overshoot", _v(s, "stages.control.controllers.fuzzy-sliding-delayed.overshoot", ".3f"),
            "reproduced" if ov is not None and ov <= OVERSHOOT_MAX else "differs",
            f"overshoot = max |x_b| after the switch-on / final orbit amplitude - 1 (at most {OVERSHOOT_MAX:g})")
        nc = ("the paper compares with the controllers of its refs. [19] (optimal SMC) and [20] (fuzzy fast "
              "terminal SMC), which are not implemented; shown instead: fuzzy against the sign-switching "
              "sliding-delayed law")
        row("Settling time shorter than refs. [19] / [20]", "15 % / 20 % shorter",
            f'{_v(s, "derived.settling_reduction_pct_vs_sign", ".0f")} % shorter than sign', "not comparable", nc)
        row("Actuator effort smaller than refs. [19] / [20]", "26 % / 35 % smaller",
            f'{_v(s, "derived.effort_reduction_pct_vs_sign_front", ".0f")} % front, '
            f'{_v(s, "derived.effort_reduction_pct_vs_sign_rear", ".0f")} % rear (RMS force vs sign)',
            "not comparable", nc)
        row("Energy smaller than refs. [19] / [20]", "34 % / 20 % less",
            f'{_v(s, "derived.energy_reduction_pct_vs_sign_front", ".0f")} % front, '
            f'{_v(s, "derived.energy_reduction_pct_vs_sign_rear", ".0f")} % rear (vs sign)', "not comparable", nc)
        def matches(key):
            return [side for side in ("front", "rear") if _get(fz, key, side) is not None
                    and abs(_get(fz, key, side) - PAPER_POWER_W[side]) <= POWER_RTOL * PAPER_POWER_W[side]]

        def ratio(key):
            r = [(_get(fz, key, side) or math.nan) / PAPER_POWER_W[side] for side in ("front", "rear")]
            return f"{r[0]:.2g}x front, {r[1]:.2g}x rear"

        def log_error(key):
            r = [abs(math.log(max(_get(fz, key, side) or 1e-300, 1e-300) / PAPER_POWER_W[side]))
                 for side in ("front", "rear")]
            return sum(r)

        printed, velocity = matches("power_paper_eq14_w"), matches("power_eq14_velocity_w")
        closer = ("the velocity reading" if log_error("power_eq14_velocity_w") < log_error("power_paper_eq14_w")
                  else "the printed reading")
        p = "stages.control.controllers.fuzzy-sliding-delayed."
        said = {2: "matches front and rear", 1: "matches one side", 0: "matches neither"}
        row("Actuator power by eq. (14)", "1.2117 kW front, 0.4114 kW rear",
            f'as printed (U SWS): {_v(s, p + "power_paper_eq14_w.front", ".1f")} W front, '
            f'{_v(s, p + "power_paper_eq14_w.rear", ".1f")} W rear; with the suspension velocity '
            f'(|U dSWS/dt|): {_v(s, p + "power_eq14_velocity_w.front", ".1f")} W front, '
            f'{_v(s, p + "power_eq14_velocity_w.rear", ".1f")} W rear',
            "reproduced" if len(printed) == 2 or len(velocity) == 2 else
            ("partly" if printed or velocity else "differs"),
            f"to the paper's values, the printed reading (a force times a length per time, not a power) is "
            f"{ratio('power_paper_eq14_w')} and {said[len(printed)]} within {POWER_RTOL:.0%}; the velocity reading "
            f"(a power) is {ratio('power_eq14_velocity_w')} and {said[len(velocity)]}; "
            f"{closer} is the one of the paper's size; both scale with the assumed nonlinear coefficients and "
            "gains the paper does not fully give")
    sr = st.get("stability_robustness")
    if sr:
        m, n = d.get("eigenvalues_matched", 0), d.get("eigenvalues_paper", 4)
        row("Closed-loop eigenvalues of the sliding design", "-0.56, -7.87, -4.6 +- 0.343j",
            f'{_v(s, "derived.eigenvalues_matched")} of {_v(s, "derived.eigenvalues_paper")} matched within '
            f"{EIG_RTOL:.0%}",
            "reproduced" if m == n else ("partly" if m else "differs"),
            "the error dynamics of the surface S = sum alpha_i e_i with the paper's alphas (docs/paper-notes.md)")
        fz = _get(sr, "robustness", "fuzzy-sliding-delayed") or {}
        py = _get(sr, "robustness", "pyragas") or {}
        row("Robust to +8 % mass", "robust",
            f'fuzzy: {_v(s, "stages.stability_robustness.robustness.fuzzy-sliding-delayed.mass_perturbed.success")}, '
            f'pyragas: {_v(s, "stages.stability_robustness.robustness.pyragas.mass_perturbed.success")}',
            "reproduced" if _get(fz, "mass_perturbed", "success") else "differs",
            "the controller designed on the nominal car drives the heavier one")
        full = _get(fz, "fullcar", 0, "success")
        row("Robust to unmodeled dynamics", "robust",
            f'full car, 0.1 rad track phase: fuzzy '
            f'{_v(s, "stages.stability_robustness.robustness.fuzzy-sliding-delayed.fullcar.0.success")}, pyragas '
            f'{_v(s, "stages.stability_robustness.robustness.pyragas.fullcar.0.success")}; Monte Carlo success fuzzy '
            f'{_v(s, "stages.stability_robustness.robustness.fuzzy-sliding-delayed.success_rate", ".0%")}, pyragas '
            f'{_v(s, "stages.stability_robustness.robustness.pyragas.success_rate", ".0%")}',
            "reproduced" if full and (fz.get("success_rate") or 0) >= 0.9 else ("partly" if full or py else "differs"),
            "the 7-DOF full car (roll, four wheels) and +-10 % random vehicles, the controller designed on the "
            "nominal half car")
        ni = _get(sr, "robustness", VARIANT)
        if ni:
            b = f"stages.stability_robustness.robustness.{VARIANT}"
            row("Robust to +8 % mass: the non-invasive variant", "robust", f'{_v(s, b + ".mass_perturbed.success")}',
                "reproduced" if _get(ni, "mass_perturbed", "success") else "differs",
                "the variant designed on the nominal car drives the heavier one")
            fn = _get(ni, "fullcar", 0, "success")
            rate = ni.get("success_rate") or 0
            row("Robust to unmodeled dynamics: the non-invasive variant", "robust",
                f'full car, 0.1 rad track phase: {_v(s, b + ".fullcar.0.success")}; Monte Carlo success '
                f'{_v(s, b + ".success_rate", ".0%")} of {_v(s, b + ".samples")} plants',
                "reproduced" if fn and rate >= 0.95 else ("partly" if fn or rate >= 0.5 else "differs"),
                "criterion: the full car and at least 95 % of the +-10 % random vehicles")
    return rows


def _stops_rows(s, st, d, row) -> None:
    """The Jump and Chaos claims again, for the car with its default bump and rebound stops."""
    jump, flagged = d.get("stops_jump"), d.get("stops_jump_flagged")
    row("Jump in 3-5 Hz: the car with bump stops", "a jump in 3-5 Hz",
        f'largest up/down difference of max |x_b| in 3-5 Hz: '
        f'{_v(s, "stages.stops_sweep.largest_up_down_gap_x_b_m", ".3g")} m, '
        f'{_v(s, "derived.stops_gap_fraction", ".1%")} of the largest max |x_b| there '
        f'({_v(s, "stages.stops_sweep.max_abs_x_b_m", ".3g")} m)',
        ("partly" if flagged else "reproduced") if jump else "differs",
        ("the up and down branches differ with the stops too" + (", but the motion there is flagged "
         "(ridechaos.validity)" if flagged else "")) if jump else
        f"no jump: with the stops the up and down branches coincide (within {JUMP_MIN_FRACTION:.0%} of the "
        "motion), the large-amplitude branch needs travel the stops take away")
    v = d.get("stops_band_verdict")
    valid = _get(st, "stops_sweep", "band_chaotic_valid_hz") or []
    flagged_hz = _get(st, "stops_sweep", "band_chaotic_flagged_hz") or []
    maps = _get(st, "stops_maps", "frequency_amplitude") or {}
    row("Chaos at A = 0.08 m in 3-5 Hz: the car with bump stops", "chaotic responses in the sweep",
        f'3-5 Hz at A = {_v(s, "stages.stops_sweep.band_amplitude_m", "g")} m: '
        f'{_v(s, "derived.stops_band_verdict")}; chaotic with valid motion at '
        f'{len(valid)} of the scan\'s frequencies there, chaotic but flagged at {len(flagged_hz)}; largest exponent '
        f'{_v(s, "stages.stops_sweep.band_max_lle_per_s", "+.3f")} 1/s; over the (frequency, amplitude) map '
        f'chaotic and valid at {len(maps.get("chaotic_valid_points", []))} points',
        "reproduced" if v == "chaotic" else ("partly" if flagged_hz else "differs"),
        "chaos with valid motion, on the stops" if v == "chaotic" else
        ("chaotic only while bottoming or off the road (ridechaos.validity flags)" if flagged_hz else
         f"the car on its stops is {v} there: the stops remove the paper's chaos"))

"""The report's index.html: self-contained (figures embedded as data URIs, no external files), written from
the run's summary only.  Every number drawn from the run is a ``<span class="v" data-src="PATH"
data-fmt="FMT">`` whose text is ``format(lookup(summary, PATH), FMT)``, which tests/test_report.py checks.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .claims import claims, finished_stages
from .format import fmt_value, lookup, value

__all__ = ["lookup", "render", "value"]


def _img(out: Path, rel: str, caption: str) -> str:
    p = out / f"{rel}.png"
    if not p.exists():
        return f'<p class="missing">figure {html.escape(rel)} was not produced</p>'
    b64 = base64.b64encode(p.read_bytes()).decode()
    return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{b64}"/>'
            f'<figcaption>{html.escape(caption)} (<code>{html.escape(rel)}.png</code>, <code>.svg</code>)'
            f'</figcaption></figure>')


def _table(header: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{h}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.88em}td,th{border:1px solid #ccc;padding:.25em .5em;
text-align:left;vertical-align:top}th{background:#f3f3f3}figure{margin:1em 0}img{max-width:100%}
figcaption{font-size:.85em;color:#555}.verdict-reproduced{color:#176117;font-weight:600}
.verdict-differs{color:#a33;font-weight:600}.verdict-partly{color:#a66a00;font-weight:600}
.verdict-not-comparable{color:#555;font-weight:600}.note{font-size:.9em;color:#555}code{font-size:.9em}
nav ul{columns:2;font-size:.9em}.failed{color:#a33;font-weight:600}
"""


def _points_text(pts: list, xname: str, xunit: str, yname: str, yunit: str) -> str:
    """A set of (x, y) grid points in words: their count and the ranges they span."""
    if not pts:
        return "nowhere on the grid"
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    return (f"at {len(pts)} grid points, {xname} {min(xs):.4g}-{max(xs):.4g} {xunit}, "
            f"{yname} {min(ys):.4g}-{max(ys):.4g} {yunit}")


def _stops_section(s: dict, st: dict, out: Path, add, V) -> None:
    """'With bump stops': the paper's question answered for the car with its default stops, in words."""
    ss = st["stops_sweep"]
    add('<h2 id="bump-stops">With bump stops</h2>')
    add('<p class="note">The same car with its default bump (jounce) and rebound stops (<code>stops.enabled = '
        'true</code>, the <code>[stops]</code> defaults of docs/paper-notes.md), where the model without them needs '
        'travel beyond any real suspension. A motion is valid when it raises none of the flags of '
        '<code>ridechaos.validity</code>: pitch, travel, bottoming (a stop force above '
        f'{V("stages.stops_sweep.bottoming_load_factor", "g")} static suspension loads), wheel lift-off, tire '
        'load.</p>')
    counts = ss.get("band_regime_counts", {})
    lo, hi = ss["band_hz"]
    verdict = ss.get("band_verdict")
    words = {"chaotic": "chaotic, with valid motion", "bottoming": "bottoming on its stops",
             "non-physical": "flagged (not valid)", "periodic": "periodic"}.get(verdict, verdict)
    add(f'<p><b>At A = {V("stages.stops_sweep.band_amplitude_m", "g")} m in {lo:g}-{hi:g} Hz the car with stops is '
        f'{html.escape(str(words))}.</b> Over the scan\'s {sum(counts.values())} frequencies there: '
        + ", ".join(f'{html.escape(k)} {V(f"stages.stops_sweep.band_regime_counts.{k}")}' for k in counts)
        + f'; largest exponent {V("stages.stops_sweep.band_max_lle_per_s", "+.3f")} 1/s; largest stop force '
        f'{V("stages.stops_sweep.band_max_stop_force_n", ".4g")} N (static suspension loads '
        f'{V("stages.stops_sweep.static_suspension_load_n.0", ".4g")} / '
        f'{V("stages.stops_sweep.static_suspension_load_n.1", ".4g")} N). Chaotic with valid motion at '
        + (", ".join(f"{f:.4g}" for f in ss.get("band_chaotic_valid_hz", [])) + " Hz" if ss.get("band_chaotic_valid_hz")
           else "no frequency")
        + "; chaotic but flagged at "
        + (", ".join(f"{f:.4g}" for f in ss.get("band_chaotic_flagged_hz", [])) + " Hz"
           if ss.get("band_chaotic_flagged_hz") else "none")
        + f'. The up and down sweeps differ by at most {V("stages.stops_sweep.largest_up_down_gap_x_b_m", ".3g")} m of '
        f'max |x_b| in {lo:g}-{hi:g} Hz (largest max |x_b| there {V("stages.stops_sweep.max_abs_x_b_m", ".3g")} m, '
        f'largest suspension deflection {V("stages.stops_sweep.max_deflection_m", ".3g")} m).</p>')
    add(_img(out, "figures/stops_sweep", "Up/down sweep with bump stops (flagged points crossed)"))
    add(_img(out, "figures/stops_lle_vs_frequency", "Largest exponent against frequency with bump stops"))
    mp = st.get("stops_maps")
    if mp:
        fa, ca = mp["frequency_amplitude"], mp["damping_amplitude"]
        add(f'<p><b>Where is there chaos with valid motion?</b> Over (frequency, amplitude) '
            f'({V("stages.stops_maps.frequency_amplitude.shape.1")} x '
            f'{V("stages.stops_maps.frequency_amplitude.shape.0")} points, each from rest): '
            + html.escape(_points_text(fa["chaotic_valid_points"], "f", "Hz", "A", "m"))
            + "; chaotic but flagged " + html.escape(_points_text(fa["chaotic_flagged_points"], "f", "Hz", "A", "m"))
            + f'. Over (stop damping, amplitude) at {V("stages.stops_maps.damping_amplitude.frequency_hz", "g")} Hz: '
            + html.escape(_points_text(ca["chaotic_valid_points"], "c_max", "N s/m", "A", "m"))
            + "; chaotic but flagged " + html.escape(_points_text(ca["chaotic_flagged_points"], "c_max", "N s/m", "A", "m"))
            + ". Flags over the (frequency, amplitude) map: "
            + (", ".join(f"{html.escape(k)} {n}" for k, n in fa["flag_counts"].items()) or "none")
            + f'; valid at {V("stages.stops_maps.frequency_amplitude.valid_fraction", ".0%")} of it.</p>')
        add(_img(out, "figures/stops_map_frequency_amplitude", "Regime, dynamics, validity and exponent over "
                                                               "frequency and amplitude, with bump stops"))
        add(_img(out, "figures/stops_map_damping_amplitude", "The same over stop damping and amplitude at the "
                                                             "paper's chaotic frequency"))
    sc = st.get("stops_control")
    if sc:
        ctl = sc["controllers"]
        add(f'<p><b>Do the paper\'s controllers still remove it, and with what force?</b> At '
            f'{V("stages.stops_control.frequency_hz", ".4g")} Hz, A = {V("stages.stops_control.amplitude_m", ".4g")} m '
            f'({html.escape(sc["where"])}):</p>')
        keys = [("chaos_removed", "", "settles on a period-1 orbit"), ("force_rms_n.front", ".1f", "force RMS front [N]"),
                ("force_rms_n.rear", ".1f", "force RMS rear [N]"), ("force_peak_n.front", ".0f", "force peak front [N]"),
                ("power_eq14_velocity_w.front", ".1f", "eq. 14 with dSWS/dt front [W]"),
                ("max_jounce_stop_force_n.front", ".0f", "jounce stop front [N]"),
                ("max_rebound_stop_force_n.rear", ".0f", "rebound stop rear [N]")]
        add(_table(["controller"] + [k[2] for k in keys] + ["validity flags"],
                   [[html.escape(name)] + [V(f"stages.stops_control.controllers.{name}.{k}", f) for k, f, _ in keys]
                    + [html.escape(", ".join(ctl[name].get("validity_flags") or []) or "valid")] for name in ctl]))


def _boundaries_section(b: dict, out: Path, add, V) -> None:
    add('<h2 id="boundaries">Boundaries: where the jump and the doubling route begin</h2>')
    low = b.get("lowest_doubling")
    text = (f'<p>Fold and period-doubling curves of the period-1 orbits in (frequency, amplitude), continued in two '
            f'parameters from the bifurcations of the branch at the configured amplitude '
            f'(<code>ridechaos curves</code>): {len(b["curves"])} curve(s), '
            f'{len(b["codim2"])} codimension-2 point(s) on them.')
    if low is not None:
        text += (f' The period-1 orbit doubles (the route to the chaos of the map) only above A = '
                 f'{V("stages.boundaries.lowest_doubling.lowest_amplitude_m", ".4g")} m, reached at '
                 f'{V("stages.boundaries.lowest_doubling.at_frequency_hz", ".4g")} Hz.')
    add(text + (" Drawn over the chaos map's regimes." if b.get("over_map") else "") + "</p>")
    if b["codim2"]:
        add(_table(["kind", "frequency [Hz]", "amplitude [m]", "curve"],
                   [[html.escape(c["kind"]), V(f"stages.boundaries.codim2.{i}.frequency_hz", ".5g"),
                     V(f"stages.boundaries.codim2.{i}.amplitude_m", ".4g"), str(c["curve"])]
                    for i, c in enumerate(b["codim2"])]))
    add(_img(out, "figures/boundaries", "Fold and period-doubling curves over the chaos map"))


def _basins_section(b: dict, out: Path, add, V) -> None:
    add('<h2 id="basins">Basins of attraction inside the hysteresis interval</h2>')
    if "skipped" in b:
        add(f'<p>Not computed: {html.escape(b["skipped"])}.</p>')
        return
    fr = b["fractions"]
    add(f'<p>At {V("stages.basins.frequency_hz", ".4g")} Hz, the middle of the hysteresis interval '
        f'[{V("stages.basins.hysteresis_hz.0", ".4g")}, {V("stages.basins.hysteresis_hz.1", ".4g")}] Hz of the car '
        f'{html.escape(b["model"])}: {V("stages.basins.slice.side")} x {V("stages.basins.slice.side")} initial '
        f'states (x_b, v_b) about the static equilibrium, each run {V("stages.basins.transient_periods")} + '
        f'{V("stages.basins.record_periods")} periods (<code>ridechaos basins</code>). Basin fractions: '
        + "; ".join(f'{html.escape(k)} ({html.escape(v["regime"])}) {V(f"stages.basins.fractions.{k}.fraction", ".3f")}'
                    f' &plusmn; {V(f"stages.basins.fractions.{k}.se", ".3f")}' for k, v in fr.items())
        + f'. Basin entropy {V("stages.basins.entropy.basin_entropy", ".3f")} &plusmn; '
          f'{V("stages.basins.entropy.basin_entropy_se", ".3f")}, boundary entropy '
          f'{V("stages.basins.entropy.boundary_entropy", ".3f")} &plusmn; '
          f'{V("stages.basins.entropy.boundary_entropy_se", ".3f")} (Daza et al. 2016; above ln 2 = 0.693 the '
          f'boundary is fractal). Disturbance margin: the smallest vertical kick of the front wheel '
          f'(<code>{html.escape(b["margin"]["direction"])}</code>, up to {V("stages.basins.margin.h_max", "g")} m/s) '
          f'that sends the car from its small orbit to another attractor is '
          f'{V("stages.basins.margin.smallest", ".3g")} m/s over the road phases tried (empty: none).</p>')
    add(_img(out, "figures/basins", "Basins in (x_b, v_b), and the disturbance margin against the road phase"))


def render(summary: dict, out: Path) -> str:
    """The whole report as one HTML string."""
    s = summary
    V = lambda p, f="": value(s, p, f)  # noqa: E731
    parts = []
    add = parts.append
    title = "ridechaos: Forcing frequency analysis and control of chaos in vehicle dynamics, reproduced"
    status = "" if s.get("success") else '<p class="failed">Some stages failed: see the flagged sections.</p>'
    add(f"<h1>{html.escape(title)}</h1>{status}")
    add(f'<p class="note">ridechaos {V("provenance.ridechaos_version")} (sources <code>'
        f'{V("provenance.code_digest")}</code>), plan {V("provenance.plan")}, '
        f'configuration hash <code>{V("provenance.config_digest")}</code>, command <code>'
        f'{V("provenance.command_line")}</code>. Every number below is read from this run\'s '
        f'<code>summary.json</code>; the data behind each figure is in <code>data/</code>, the tables in '
        f'<code>tables/</code>.</p>')
    if s.get("stages", {}).get("explorer", {}).get("success"):
        add('<p class="note">Explore the sweep interactively: <a href="explorer.html">explorer.html</a> (a click on '
            'a swept frequency shows its run; the page works offline). The live explorer with sliders is '
            '<code>ridechaos explore</code>.</p>')
    if s.get("stages", {}).get("fmu", {}).get("success"):
        add('<p class="note">The passive half car of this configuration as an FMI 2.0 co-simulation FMU (for '
            'Simulink, OpenModelica, CarSim or fmpy): <code>data/halfcar_passive.fmu</code>.</p>')
    toc = [("paper-vs-ridechaos", "Paper vs ridechaos"), ("parameters", "Table 1: parameters"),
           ("table2", "Table 2: natural frequencies"), ("speed", "Speed and frequency"),
           ("simulation", "Simulation"), ("figure2", "Figure 2: sweeps, jumps and branches"),
           ("bifurcation", "Bifurcation diagram"), ("lle-scan", "Largest exponent against frequency"),
           ("lyapunov", "Largest exponent at the chaotic point"), ("sections", "Poincaré sections and spectra"),
           ("chaos-map", "Chaos map"), ("control", "Chaos control: Figures 4-6"),
           ("stability", "Closed-loop eigenvalues and Floquet multipliers"), ("robustness", "Robustness"),
           ("ride", "Ride against speed"), ("bump-stops", "With bump stops"), ("boundaries", "Boundaries"),
           ("basins", "Basins of attraction"), ("stages", "Stages")]
    add("<nav><ul>" + "".join(f'<li><a href="#{a}">{html.escape(t)}</a></li>' for a, t in toc) + "</ul></nav>")

    # paper vs ridechaos
    rows = [[html.escape(c["claim"]), html.escape(c["paper"]), c["ours"],
             f'<span class="verdict-{c["verdict"].replace(" ", "-")}">{html.escape(c["verdict"])}</span>',
             html.escape(c["why"])] for c in claims(s)]
    add('<h2 id="paper-vs-ridechaos">Paper vs ridechaos</h2>')
    add(_table(["claim", "paper", "ridechaos", "verdict", "why"], rows))

    st = finished_stages(s)
    if "parameters" in st:
        add('<h2 id="parameters">Table 1: parameters</h2><p class="note">The nonlinear coefficients are not '
            "given by the paper: they are assumptions of ridechaos, chosen so that the paper's qualitative "
            "claims hold (docs/paper-notes.md).</p>")
        add(_table(["key", "value", "unit", "meaning", "source"],
                   [[f"<code>{r['key']}</code>", V(f"stages.parameters.rows.{i}.value", "g"), html.escape(r["unit"]),
                     html.escape(r["meaning"]), html.escape(r["source"])]
                    for i, r in enumerate(st["parameters"]["rows"])]))
    if "modes" in st:
        m = st["modes"]
        add('<h2 id="table2">Table 2: natural frequencies</h2>')
        add(_table(["mode", "ridechaos [Hz]", "paper [Hz]", "paper's ref. [10] [Hz]"],
                   [[html.escape(n), V(f"stages.modes.natural_frequencies_hz.{i}", ".4f"),
                     f"{m['paper_hz'][i]:.4f}", f"{m['ref10_hz'][i]:.2f}"] for i, n in enumerate(m["mode_names"])]))
        add(f'<h2 id="speed">Speed and frequency</h2><p>f = v / &lambda; with &lambda; = '
            f'{V("stages.modes.wavelength_m", "g")} m (the paper\'s ref. [6]).</p>')
        add(_table(["frequency [Hz]", "ridechaos speed [km/h]", "paper [km/h]"],
                   [[V(f"stages.modes.speeds.{i}.frequency_hz", "g"), V(f"stages.modes.speeds.{i}.speed_kmh", ".2f"),
                     f"{r['paper_kmh']:.2f}"] for i, r in enumerate(m["speeds"])]))
    if "simulation" in st:
        add('<h2 id="simulation">Simulation</h2>')
        add(f'<p>{V("stages.simulation.periods")} forcing periods on the defaults: '
            f'{V("stages.simulation.message")}.</p>')
        add(_img(out, "figures/simulation", "Time histories on the defaults"))
    if "sweep" in st:
        sw = st["sweep"]
        add('<h2 id="figure2">Figure 2: up/down sweeps, jumps and the continued branch</h2>')
        jumps = sw.get("jumps", [])
        if jumps:
            add("<p>Hysteresis intervals (the up and down branches differ): "
                + ", ".join(f'[{V(f"stages.sweep.jumps.{i}.f_low_hz", ".4g")}, '
                            f'{V(f"stages.sweep.jumps.{i}.f_high_hz", ".4g")}] Hz' for i in range(len(jumps)))
                + f' ({V("stages.sweep.num")} frequencies).</p>')
        else:
            add("<p>No hysteresis interval was found.</p>")
        add(_img(out, "figures/figure2_sweep", "Figure 2: max |state| against forcing frequency, up and down"))
        cont = sw.get("continuation", {})
        if cont.get("success"):
            bifs = cont.get("bifurcations", [])
            add("<p>Period-1 orbits continued by pseudo-arclength, stable (solid) and unstable (dashed)"
                + (": " + ", ".join(f'{html.escape(b["kind"])} at {V(f"stages.sweep.continuation.bifurcations.{i}.frequency_hz", ".4g")} Hz'
                                    for i, b in enumerate(bifs)) if bifs else "") + ".</p>")
            add(_img(out, "figures/figure2_continuation", "Continued period-1 branch over the sweep"))
        else:
            add(f'<p class="failed">The continuation failed: {V("stages.sweep.continuation.message")}</p>')
        add('<h2 id="bifurcation">Bifurcation diagram</h2>')
        add(_img(out, "figures/bifurcation_up", "Stroboscopic samples of x_b along the up sweep"))
        add(_img(out, "figures/bifurcation_down", "Stroboscopic samples of x_b along the down sweep"))
    if "lyapunov_scan" in st:
        sc = st["lyapunov_scan"]
        add('<h2 id="lle-scan">Largest exponent against frequency</h2>')
        add(f'<p>Each frequency from rest, {V("stages.lyapunov_scan.transient_periods")} periods of transient, '
            f'then {V("stages.lyapunov_scan.periods")} periods with a twin trajectory; the largest exponent is '
            f'{V("stages.lyapunov_scan.max_lle_per_s", ".3f")} 1/s. Regimes: '
            + ", ".join(f'{html.escape(k)} {V(f"stages.lyapunov_scan.regime_counts.{k}")}' for k in sc["regime_counts"])
            + ".</p>")
        add(_img(out, "figures/lle_vs_frequency", "Largest Lyapunov exponent against frequency"))
    if "lyapunov" in st:
        add('<h2 id="lyapunov">Largest exponent at the chaotic point</h2>')
        add(f'<p>At f = {V("stages.lyapunov.frequency_hz", "g")} Hz: variational '
            f'{V("stages.lyapunov.variational.exponents.0", "+.4f")} 1/s (95 % band '
            f'[{V("stages.lyapunov.variational.band.0.0", "+.4f")}, {V("stages.lyapunov.variational.band.0.1", "+.4f")}]), '
            f'two-trajectory {V("stages.lyapunov.two_trajectory.exponents.0", "+.4f")} 1/s.</p>')
        add(_img(out, "figures/lyapunov", "Running estimates of the exponents"))
    if "sections" in st:
        add('<h2 id="sections">Poincaré sections and spectra</h2>')
        sec = st["sections"]
        if "note" in sec:
            add(f'<p class="note">{html.escape(sec["note"])}</p>')
        for kind in ("periodic", "quasi-periodic", "chaotic"):
            if kind not in sec:
                continue
            tag = kind.replace("-", "_")
            add(f'<h3>{kind.capitalize()}: f = {V(f"stages.sections.{kind}.frequency_hz", ".4g")} Hz</h3>'
                f'<p>{V(f"stages.sections.{kind}.poincare.n_points")} section points; broadband fraction '
                f'{V(f"stages.sections.{kind}.broadband_fraction", ".3g")}; 0-1 test K = '
                f'{V(f"stages.sections.{kind}.k_01", ".3f")}.</p>')
            add(_img(out, f"figures/poincare_{tag}", f"Poincaré section (v_b = 0, downward), {kind}"))
            add(_img(out, f"figures/spectrum_{tag}", f"Welch spectrum of x_b, {kind}"))
    if "chaos_map" in st:
        cm = st["chaos_map"]
        add('<h2 id="chaos-map">Chaos map</h2>')
        add(f'<p>{V("stages.chaos_map.shape.0")} amplitudes x {V("stages.chaos_map.shape.1")} frequencies, each '
            f'from rest: chaotic at {V("stages.chaos_map.chaotic_fraction", ".0%")} of the points. Regimes: '
            + ", ".join(f'{html.escape(k)} {V(f"stages.chaos_map.regime_fractions.{k}", ".0%")}'
                        for k in cm["regime_fractions"]) + ".</p>")
        add(_img(out, "figures/chaos_map", "Regime and largest exponent over frequency and amplitude"))
    if "control" in st:
        ctl = st["control"]["controllers"]
        add(f'<h2 id="control">Chaos control at f = {V("stages.control.frequency_hz", "g")} Hz: Figures 4-6</h2>')
        add(_img(out, "figures/figures4_6_control", "Body heave, actuator forces (Fig. 4), suspension working space "
                                                    "(Fig. 5) and U x SWS (Fig. 6) per controller"))
        keys = [("chaos_removed", "", "chaos removed"), ("settling_time_s", ".2f", "settling [s]"),
                ("overshoot", ".3f", "overshoot"), ("force_rms_n.front", ".1f", "force RMS front [N]"),
                ("force_rms_n.rear", ".1f", "force RMS rear [N]"), ("power_paper_eq14_w.front", ".1f", "eq. 14 front [W]"),
                ("power_paper_eq14_w.rear", ".1f", "eq. 14 rear [W]"),
                ("power_eq14_velocity_w.front", ".1f", "eq. 14 with dSWS/dt front [W]"),
                ("power_eq14_velocity_w.rear", ".1f", "eq. 14 with dSWS/dt rear [W]"), ("energy_j.front", ".0f", "energy front [J]"),
                ("chattering_index_n2.front", ".3g", "chattering front [N^2]"),
                ("iso2631_wk_rms_m_s2", ".3f", "ISO 2631 a_w [m/s^2]"),
                ("steady_force_n.front", ".3g", "steady force front [N]"),
                ("steady_force_n.rear", ".3g", "steady force rear [N]")]
        add(_table(["controller"] + [k[2] for k in keys],
                   [[html.escape(name)] + [V(f"stages.control.controllers.{name}.{k}", f) for k, f, _ in keys]
                    for name in ctl]))
    if "stability_robustness" in st:
        sr = st["stability_robustness"]
        add('<h2 id="stability">Closed-loop eigenvalues and Floquet multipliers</h2>')
        eig = sr["sliding_error_eigenvalues"]
        ours = [(k, i) for k in eig for i in range(len(eig[k]))]
        add("<p>The sliding design's error dynamics (heave and pitch) beside the paper's eigenvalues:</p>")
        n = max(len(ours), len(sr["paper_eigenvalues"]))
        rows = []
        for j in range(n):
            o = (f'{V(f"stages.stability_robustness.sliding_error_eigenvalues.{ours[j][0]}.{ours[j][1]}.0", ".3g")} '
                 f'{V(f"stages.stability_robustness.sliding_error_eigenvalues.{ours[j][0]}.{ours[j][1]}.1", "+.3g")}j '
                 f'({ours[j][0]})') if j < len(ours) else ""
            p = sr["paper_eigenvalues"][j] if j < len(sr["paper_eigenvalues"]) else None
            rows.append([o, f"{p[0]:.3g} {p[1]:+.3g}j" if p else ""])
        add(_table(["ridechaos", "paper"], rows))
        add(f'<p>Pyragas loop on the period-1 orbit: largest |Floquet multiplier| '
            f'{V("stages.stability_robustness.pyragas_floquet.max_abs_multiplier", ".4f")} '
            f'(stable: {V("stages.stability_robustness.pyragas_floquet.stable")}), from the discretised monodromy '
            f'of dimension {V("stages.stability_robustness.pyragas_floquet.dimension")}.</p>')
        add('<h2 id="robustness">Robustness</h2>')
        rb = sr["robustness"]
        rows = []
        for name in rb:
            base = f"stages.stability_robustness.robustness.{name}"
            rows.append([html.escape(name), V(f"{base}.mass_factor", "g"), V(f"{base}.mass_perturbed.success"),
                         V(f"{base}.fullcar.0.success"), V(f"{base}.samples"), V(f"{base}.success_rate", ".0%")])
        add(_table(["controller", "mass factor", "passes with the heavier car", "full car, 0.1 rad track phase",
                    "Monte Carlo plants (+-10 %)", "success rate"], rows))
    if "ride" in st:
        rd = st["ride"]
        j = rd["speeds_kmh"].index(rd["quoted_speed_kmh"])
        last = len(rd["speeds_kmh"]) - 1
        add('<h2 id="ride">Ride against speed</h2>')
        add(f'<p>The passive car on ISO 8608 roads of classes {", ".join(rd["classes"])} at '
            f'{V("stages.ride.speeds_kmh.0", ".0f")}-{V(f"stages.ride.speeds_kmh.{last}", ".0f")} '
            f'km/h, {V("stages.ride.realisations")} seeded realisations of {V("stages.ride.duration_s", "g")} s each '
            f'(bands: 95 % of the mean). At {V("stages.ride.quoted_speed_kmh", ".0f")} km/h the ISO 2631-1 '
            f'frequency-weighted seat acceleration a_w and the comfort reaction of Annex C are: '
            + "; ".join(f'class {c}: {V(f"stages.ride.by_class.{c}.a_w_seat_m_s2.mean.{j}", ".3f")} m/s^2, '
                        f'{V(f"stages.ride.by_class.{c}.comfort.{j}")} (rear dynamic load coefficient '
                        f'{V(f"stages.ride.by_class.{c}.dlc_rear.mean.{j}", ".3f")})' for c in rd["classes"])
            + '.</p>')
        add(_img(out, "figures/ride_vs_speed", "Seat a_w and rear dynamic load coefficient against speed, ISO 8608 "
                                                "classes"))
    if "ride_carpet" in st:
        rc_ = st["ride_carpet"]
        if "ride" not in st:
            add('<h2 id="ride">Ride against speed</h2>')
        add(f'<p>Comfort against road holding at the paper\'s chaotic point ({V("stages.ride_carpet.frequency_hz", "g")} Hz, '
            f'A = {V("stages.ride_carpet.amplitude_m", "g")} m): the passive car over {html.escape(rc_["x_key"])} x '
            f'{html.escape(rc_["y_key"])} (x0.5-x2 of Table 1), and the controllers on the same axes (a_w of the body '
            'heave, rear dynamic load coefficient, over the second half of the controlled stretch): '
            + "; ".join(f'{html.escape(k)}: a_w {V(f"stages.ride_carpet.controllers.{k}.a_w_m_s2", ".3g")} m/s^2, DLC '
                        f'{V(f"stages.ride_carpet.controllers.{k}.dlc_rear", ".3g")}' for k in rc_["controllers"])
            + '.</p>')
        add(_img(out, "figures/ride_carpet", "Comfort against road holding: passive designs and the controllers"))
    if "stops_sweep" in st:
        _stops_section(s, st, out, add, V)
    if "boundaries" in st:
        _boundaries_section(st["boundaries"], out, add, V)
    if "basins" in st:
        _basins_section(st["basins"], out, add, V)
    add('<h2 id="stages">Stages</h2>')
    failed = set(s.get("stages", {})) - set(st)
    add(_table(["stage", "computed in [s]", "reused from the cache", "result"],
               [[html.escape(k), V(f"timing.{k}.seconds", ".1f"), V(f"timing.{k}.cached"),
                 f'<span class="failed">failed: {V(f"stages.{k}.message")}</span>' if k in failed else "done"]
                for k in s.get("timing", {})]))
    body = "\n".join(parts)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")

"""Figures: one function per figure kind, consistent style, SI labels."""

from __future__ import annotations

import os
from pathlib import Path

from .io import atomic_path

__all__ = ["plot_branch", "plot_lle_scan", "plot_control", "plot_control_comparison", "plot_delay_map", "plot_gain_map", "plot_map", "plot_bifurcation", "plot_lyapunov", "plot_poincare", "plot_simulation", "plot_spectrum", "plot_sweep", "save_figure"]

_STYLE = {"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "figure.dpi": 120, "savefig.bbox": "tight"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(_STYLE)
    return plt


def regime_colours(plt):
    """One RGBA row per :data:`ridechaos.analysis.classify.LABELS` code, fixed per label: the first 13 as the maps
    have drawn them (tab20 sampled evenly over those 13), then a grey for ``no-design``."""
    import numpy as np

    from .analysis.classify import LABELS

    first = plt.cm.tab20(np.linspace(0, 1, 13))
    grey = np.array([[0.45, 0.45, 0.45, 1.0]] * (len(LABELS) - 13))
    return np.vstack([first, grey])


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Save atomically; the format follows the file suffix (png, svg, pdf)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt)
    return Path(path)


def plot_simulation(result, path: str | os.PathLike) -> Path:
    """Time series of x_b, theta, x_f, x_r and road inputs, and the (x_b, v_b) phase portrait of the window."""
    plt = _pyplot()
    t = result.time
    y = result.states
    out = result.outputs
    fig = plt.figure(figsize=(10, 7))
    grid = fig.add_gridspec(4, 2, width_ratios=(2.2, 1))
    panels = [(0, "body heave $x_b$ [m]"), (1, r"pitch $\theta$ [rad]"), (2, "front wheel $x_f$ [m]"),
              (3, "rear wheel $x_r$ [m]")]
    for row, (i, label) in enumerate(panels):
        ax = fig.add_subplot(grid[row, 0])
        if i in (2, 3) and len(out):
            ax.plot(t, out[:, i - 2], lw=0.4, color="0.7", label="road $X_{%sd}$" % "fr"[i - 2])
        ax.plot(t, y[:, i], lw=0.6, color="C0", label=label.split(" [")[0])
        if i in (2, 3):
            ax.legend(loc="upper right", fontsize=7)
        ax.set_ylabel(label)
        if row == 3:
            ax.set_xlabel("time $t$ [s]")
    ax = fig.add_subplot(grid[:, 1])
    w0, w1 = result.window
    sel = (t >= w0) & (t <= w1)
    ax.plot(y[sel, 0], y[sel, 4], lw=0.4, color="C1")
    if len(result.strobe_time):
        ss = (result.strobe_time >= w0) & (result.strobe_time <= w1)
        ax.plot(result.strobe_states[ss, 0], result.strobe_states[ss, 4], ".", ms=3, color="k",
                label="stroboscopic")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_xlabel("$x_b$ [m]")
    ax.set_ylabel("$v_b$ [m/s]")
    ax.set_title(f"phase portrait, t in [{w0:.3g}, {w1:.3g}] s", fontsize=9)
    status = "" if result.success else f"  FAILED: {result.message}"
    fig.suptitle(f"ridechaos simulate: {result.config.road.kind} road{status}", fontsize=10)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_sweep(result, path: str | os.PathLike) -> Path:
    """The paper's Figure 2: max |x_b|, max |theta|, max |x_r|, max |x_f| against the swept value, up and down.

    Hysteresis intervals are shaded yellow; flagged values (non-physical or diverged) are marked with
    crosses on the branch that is flagged.
    """
    import numpy as np

    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [("x_b", r"(a) max $|x_b|$ [m]"), ("theta", r"(b) max $|\theta|$ [rad]"),
              ("x_r", r"(c) max $|x_r|$ [m]"), ("x_f", r"(d) max $|x_f|$ [m]")]
    v = result.values
    flagged = result.nonphysical | result.diverged
    for ax, (name, label) in zip(axes.ravel(), panels):
        data = result.channel(name)
        for jump in result.jumps:
            ax.axvspan(jump.f_low, jump.f_high, color="gold", alpha=0.25, lw=0)
        for d, (direction, color, marker) in enumerate((("up", "C0", "^"), ("down", "C3", "v"))):
            ax.plot(v, data[d], marker=marker, ms=2.5, lw=0.8, color=color, label=f"{direction} sweep")
            if flagged[d].any():
                ax.plot(v[flagged[d]], data[d][flagged[d]], "x", ms=4, color=color, alpha=0.7)
        ax.set_ylabel(label)
    xlabel = "forcing frequency $f$ [Hz]" if result.param == "road.frequency" else result.param
    for ax in axes[1]:
        ax.set_xlabel(xlabel)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    import matplotlib.patches as mpatches
    import matplotlib.lines as mlines

    handles += [mpatches.Patch(color="gold", alpha=0.25, label="hysteresis"),
                mlines.Line2D([], [], color="0.3", marker="x", ls="", label="flagged (non-physical)")]
    axes[0, 0].legend(handles=handles, fontsize=7, loc="upper right")
    if not np.all(np.isfinite(result.max_abs)):
        fig.text(0.01, 0.01, "gaps: runs that diverged", fontsize=7)
    fig.suptitle("Up/down sweep (continuation)", fontsize=10)
    fig.tight_layout()
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_poincare(result, path: str | os.PathLike, *, x: str | None = None, y: str | None = None) -> Path:
    """Scatter of a Poincaré section in the (x, y) state plane.

    Defaults: (x_b, v_b) for the stroboscopic section; for a plane section two
    coordinates other than the plane's, (x_b or theta, omega or v_b).
    """
    plt = _pyplot()
    names = list(result.state_names)
    plane = result.description.split(" =")[0] if result.kind == "plane" else None
    if x is None:
        x = "x_b" if plane != "x_b" else "theta"
    if y is None:
        y = ("omega" if plane != "omega" else "v_b") if plane else "v_b"
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(result.points[:, names.index(x)], result.points[:, names.index(y)], ".", ms=2, color="k")
    units = {"x_b": "m", "theta": "rad", "x_f": "m", "x_r": "m", "v_b": "m/s", "omega": "rad/s", "v_f": "m/s",
             "v_r": "m/s"}
    ax.set_xlabel(f"${x}$ [{units[x]}]".replace("theta", r"\theta").replace("omega", r"\omega"))
    ax.set_ylabel(f"${y}$ [{units[y]}]".replace("theta", r"\theta").replace("omega", r"\omega"))
    ax.set_title(f"Poincaré section: {result.description} ({result.time.size} points)", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_bifurcation(result, path: str | os.PathLike) -> Path:
    """Bifurcation diagram: stroboscopic samples of one state against the parameter."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    v = np.repeat(result.values, result.samples.shape[1])
    ax.plot(v, result.samples.ravel(), ",", color="k", alpha=0.6)
    ax.plot(v, result.samples.ravel(), ".", ms=0.8, color="k", alpha=0.4)
    xlabel = "forcing frequency $f$ [Hz]" if result.param == "road.frequency" else result.param
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"{result.state} at $t = kT$")
    cont = "with continuation" if result.continuation else "each value from rest"
    ax.set_title(f"Bifurcation diagram ({cont})", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_lyapunov(result, path: str | os.PathLike) -> Path:
    """Running estimates of the Lyapunov exponents against time, with the final 95 % bands."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(result.running.shape[1]):
        color = f"C{i % 10}"
        ax.plot(result.running_time, result.running[:, i], lw=0.8, color=color,
                label=rf"$\lambda_{i + 1}$ = {result.exponents[i]:+.4f} 1/s")
        ax.axhspan(result.band[i, 0], result.band[i, 1], color=color, alpha=0.15, lw=0)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("measurement time [s]")
    ax.set_ylabel("running estimate [1/s]")
    ax.set_title(f"Lyapunov exponents ({result.method}); shaded: 95 % batch-means bands", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_spectrum(spectrum, path: str | os.PathLike, *, state: str = "x_b", zero_one=None) -> Path:
    """Welch power spectral density (log scale) with the main peaks marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(spectrum.frequency_hz[1:], spectrum.psd[1:], lw=0.8, color="C0")
    for f in spectrum.peaks_hz[:5]:
        ax.axvline(f, color="C3", lw=0.5, alpha=0.6)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"PSD of {state} [unit$^2$/Hz]")
    extra = f", 0-1 test K = {zero_one.k:.3f}" if zero_one is not None and zero_one.success else ""
    ax.set_title(f"Welch spectrum of {state}: broadband fraction {spectrum.broadband_fraction:.3g}{extra}",
                 fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_branch(branch, path: str | os.PathLike, *, sweep=None, channel: str = "x_b") -> Path:
    """A continued branch (max |x_b| over the orbit; stable solid, unstable dashed), bifurcations marked,
    over an up/down sweep when given."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if sweep is not None:
        data = sweep.channel(channel)
        ax.plot(sweep.values, data[0], "^", ms=2.5, color="C0", alpha=0.6, label="up sweep")
        ax.plot(sweep.values, data[1], "v", ms=2.5, color="C3", alpha=0.6, label="down sweep")
    p, a, st = branch.p, branch.amplitude, branch.stable
    for stable, style in ((True, "-"), (False, "--")):
        y = np.where(st == stable, a, np.nan)
        ax.plot(p, y, style, color="k", lw=1.2, label=f"period-{branch.k} orbits, {'stable' if stable else 'unstable'}")
    marks = {"fold": "o", "period-doubling": "s", "neimark-sacker": "D"}
    for b in branch.bifurcations:
        ax.plot(b.p, np.interp(b.p, p if p[-1] >= p[0] else p[::-1], a if p[-1] >= p[0] else a[::-1]),
                marks[b.kind], ms=6, mfc="none", color="C2")
        ax.annotate(b.kind, (b.p, 0), xytext=(0, 4), textcoords="offset points", fontsize=7, rotation=90)
    ax.set_xlabel("forcing frequency $f$ [Hz]" if branch.param == "road.frequency" else branch.param)
    ax.set_ylabel(f"max $|{channel}|$ over the orbit")
    ax.legend(fontsize=7)
    ax.set_title("Continuation of periodic orbits (pseudo-arclength)", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_curves(study, path: str | os.PathLike, *, over=None) -> Path:
    """Two-parameter curves (fold, period doubling, Neimark-Sacker; neutral-saddle parts dotted) with their
    codimension-2 points marked, alone or over the regime of a map store ``over`` (an xarray Dataset of
    ``ridechaos map``, with the same two keys)."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.2), layout="constrained")
    kx, ky = study.keys
    if over is not None:
        from matplotlib.colors import BoundaryNorm, ListedColormap
        from matplotlib.patches import Patch

        from .analysis.classify import LABELS

        v = over["regime"].values
        xs, ys = over["x"].values, over["y"].values
        if over["x"].attrs.get("key") == ky:  # the map's axes the other way round
            v, xs, ys = v.T, ys, xs
        colours = regime_colours(plt)
        ax.pcolormesh(xs, ys, np.where(v >= 0, v, np.nan).astype(float), cmap=ListedColormap(colours),
                      norm=BoundaryNorm(np.arange(-0.5, len(LABELS) + 0.5), len(LABELS)), shading="nearest",
                      alpha=0.55)
        present = sorted({int(c) for c in v.ravel() if c >= 0})
        leg = ax.legend(handles=[Patch(color=colours[c], alpha=0.55, label=LABELS[c]) for c in present],
                        fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 0.5), title="map regime",
                        title_fontsize=7)
        ax.add_artist(leg)
    colour = {"fold": "C0", "period-doubling": "C3", "neimark-sacker": "C2", "flip": "C3"}
    seen = set()
    boundary = False
    for c in study.curves:
        if not c.p.shape[0]:
            continue
        if c.critical is not None:  # a controlled loop's stability boundary, coloured by how control is lost
            boundary = True
            for kind in sorted(set(c.critical.tolist())):
                on = c.critical == kind
                # each point's segment to the next in that colour (a corner's segment is left out)
                seg = on[:-1] & on[1:]
                label = f"control lost by a {kind} multiplier"
                for j in np.flatnonzero(seg):
                    ax.plot(c.p[j:j + 2, 0], c.p[j:j + 2, 1], "-", color=colour[kind], lw=1.6,
                            label=None if label in seen else label)
                    seen.add(label)
                if not seg.any():
                    ax.plot(c.p[on, 0], c.p[on, 1], ".", color=colour[kind], label=None if label in seen else label)
                    seen.add(label)
            continue
        label = f"{c.kind} (period {c.k})"
        ax.plot(c.p[:, 0], c.p[:, 1], "-", color=colour[c.kind], lw=1.4, label=None if label in seen else label)
        seen.add(label)
        if c.neutral_saddle.any():
            ax.plot(np.where(c.neutral_saddle, c.p[:, 0], np.nan), np.where(c.neutral_saddle, c.p[:, 1], np.nan),
                    ":", color="w", lw=1.4)
    marks = {"cusp": "^", "fold-flip": "s", "1:1 resonance": "D", "1:2 resonance": "o", "1:3 resonance": "p",
             "1:4 resonance": "h", "generalised period doubling": "*", "flip-neimark-sacker": "v",
             "double neimark-sacker": "<", "fold-neimark-sacker": ">"}
    done = set()
    for c in study.curves:
        for q in c.codim2:
            ax.plot(q.p[0], q.p[1], marks.get(q.kind, "x"), ms=8, mfc="none", mec="k", mew=1.2,
                    label=None if q.kind in done else q.kind)
            done.add(q.kind)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    if seen or done:
        ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(1.01, 0.0))
    else:
        ax.text(0.5, 0.5, "no curve: the branch has no fold or doubling to start from", transform=ax.transAxes,
                ha="center", fontsize=9)
    ax.set_title("Stability boundary of the controlled orbit (its multipliers on the unit circle)" if boundary else
                 "Codimension-1 curves of periodic orbits (two-parameter continuation)", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_basins(sl, path: str | os.PathLike) -> Path:
    """A basin slice: the attractor labels as a categorical map (failed runs and unresolved points in grey),
    each attractor's regime and basin fraction in the legend, the entropies in the title; with a disturbance
    margin, a second panel of the margin against the road phase."""
    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    plt = _pyplot()
    panels = 2 if sl.margin is not None and "skipped" not in sl.margin else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.4 * panels + 1.6, 5.0), squeeze=False, layout="constrained")
    ax = axes[0][0]
    labs = [a.label for a in sl.attractors]
    codes = [-2, -1] + labs
    colours = ["#bbbbbb", "#555555"] + [plt.cm.tab10(i % 10) for i in range(len(labs))]
    m = np.full(sl.labels.shape, np.nan)
    for k, c in enumerate(codes):
        m[sl.labels == c] = k
    ax.pcolormesh(sl.xaxis.values, sl.yaxis.values, m, cmap=ListedColormap(colours),
                  norm=BoundaryNorm(np.arange(-0.5, len(codes) + 0.5), len(codes)), shading="nearest")
    fr = sl.fractions()
    handles = [Patch(color=colours[2 + i], label=f"{a.label}: {a.regime}, {fr[str(a.label)]['fraction']:.3f}")
               for i, a in enumerate(sl.attractors)]
    for name, k in (("unresolved", 0), ("failed", 1)):
        if name in fr:
            handles.append(Patch(color=colours[k], label=f"{name}, {fr[name]['fraction']:.3f}"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="attractor, "
              "fraction", title_fontsize=7)
    ax.set_xlabel(sl.xaxis.name)
    ax.set_ylabel(sl.yaxis.name)
    e = sl.entropy
    ax.set_title(f"Basins: S_b = {e['basin_entropy']:.3f}, S_bb = {e['boundary_entropy']:.3f}", fontsize=9)
    if panels == 2:
        a2 = axes[0][1]
        mg = sl.margin
        ph, v = np.asarray(mg["phase"]), np.asarray(mg["margin"], dtype=float)
        a2.plot(ph, v, "o-", color="C3", label="leaves the small orbit's basin")
        a2.plot(ph[~np.isfinite(v)], np.full((~np.isfinite(v)).sum(), mg["h_max"]), "^", color="C2",
                label=f"stays up to {mg['h_max']:g}")
        a2.set_xlabel("road phase at the disturbance [rad]")
        a2.set_ylabel(f"smallest perturbation of {mg['direction']}")
        a2.set_ylim(bottom=0)
        a2.legend(fontsize=7)
        a2.set_title("Disturbance margin", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_basin_continuation(res: dict, path: str | os.PathLike) -> Path:
    """Global continuation of basins: the basin fraction of each matched attractor against the parameter,
    stacked (failed and unresolved points on top, in grey)."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    v = np.asarray(res["values"])
    rows = [np.asarray(t["fraction"]) for t in res["attractors"]]
    labels = []
    for t in res["attractors"]:
        regimes = sorted({r for r in t["regime"] if r})
        labels.append(f"{t['id']}: {', '.join(regimes)}")
    rows += [np.asarray(res["unresolved"]), np.asarray(res["failed"])]
    labels += ["unresolved", "failed"]
    colours = [plt.cm.tab10(i % 10) for i in range(len(res["attractors"]))] + ["#bbbbbb", "#555555"]
    ax.stackplot(v, *rows, labels=labels, colors=colours, alpha=0.85)
    ax.set_xlim(v.min(), v.max())
    ax.set_ylim(0, 1)
    ax.set_xlabel(res["param"])
    ax.set_ylabel("basin fraction of the slice")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Basin fractions of the matched attractors (global continuation)", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_control(run, path: str | os.PathLike) -> Path:
    """A controlled run: x_b and theta (chaos, then its removal), actuator forces (the paper's Fig. 4),
    suspension working space (Fig. 5), power U * SWS (Fig. 6), sliding surface and gain."""
    plt = _pyplot()
    t = run.t
    fig, ax = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    ax[0].plot(t, run.y[:, 0], lw=0.6, label="x_b [m]")
    ax[0].plot(t, run.y[:, 1], lw=0.6, label="theta [rad]")
    ax[0].set_ylabel("body")
    for k, (name, lab) in enumerate((("u_f", "front"), ("u_r", "rear"))):
        ax[1].plot(t, run.output(name) / 1e3, lw=0.5, label=lab)
        sws = run.output("suspension_deflection_" + name[-1])
        ax[2].plot(t, sws, lw=0.5, label=lab)
        ax[3].plot(t, run.output(name) * sws / 1e3, lw=0.5, label=lab)
    ax[1].set_ylabel("actuator force [kN]")
    ax[2].set_ylabel("suspension working space [m]")
    ax[3].set_ylabel("U * SWS [kN m]")
    ax[4].plot(t, run.output("sliding_surface_heave"), lw=0.6, label="S heave [m/s]")
    ax[4].plot(t, run.output("sliding_surface_pitch"), lw=0.6, label="S pitch [rad/s]")
    ax4b = ax[4].twinx()
    ax4b.plot(t, run.output("switching_gain_heave"), lw=0.6, color="k", alpha=0.5, label="K heave")
    ax4b.set_ylabel("switching gain K")
    ax[4].set_ylabel("sliding surface")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        a.axvline(run.t_on, color="r", lw=0.8, ls="--")
        a.legend(loc="upper right", fontsize=7)
    ax[0].set_title(f"{run.controller}: control on at t = {run.t_on:.2f} s (dashed)")
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_control_comparison(runs, path: str | os.PathLike) -> Path:
    """Figures 4-6 side by side: one column per controller (forces, SWS, power U * SWS)."""
    plt = _pyplot()
    fig, ax = plt.subplots(4, len(runs), figsize=(3.2 * len(runs), 9), sharex=True, squeeze=False)
    for j, run in enumerate(runs):
        t = run.t
        ax[0, j].plot(t, run.y[:, 0], lw=0.5)
        for name, lab in (("u_f", "front"), ("u_r", "rear")):
            sws = run.output("suspension_deflection_" + name[-1])
            ax[1, j].plot(t, run.output(name) / 1e3, lw=0.5, label=lab)
            ax[2, j].plot(t, sws, lw=0.5, label=lab)
            ax[3, j].plot(t, run.output(name) * sws / 1e3, lw=0.5, label=lab)
        ax[0, j].set_title(run.controller, fontsize=9)
        ax[3, j].set_xlabel("time [s]")
        for a in ax[:, j]:
            a.axvline(run.t_on, color="r", lw=0.8, ls="--")
    for i, lab in enumerate(("x_b [m]", "force [kN] (Fig. 4)", "SWS [m] (Fig. 5)", "U * SWS [kN m] (Fig. 6)")):
        ax[i, 0].set_ylabel(lab)
    ax[1, 0].legend(fontsize=7)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_gain_map(ds, path: str | os.PathLike) -> Path:
    """The Pyragas gain map: max |Floquet multiplier| of the loop on the UPO over (kv_heave, kv_pitch), the
    stability boundary |mu| = 1 drawn in black."""
    import numpy as np

    plt = _pyplot()
    m = ds["max_abs_multiplier"].values
    x, y = ds["kv_heave"].values, ds["kv_pitch"].values
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    from matplotlib.colors import TwoSlopeNorm

    lo, hi = float(np.nanmin(m)), float(np.nanmax(m))
    norm = TwoSlopeNorm(vcenter=1.0, vmin=min(lo, 0.99), vmax=max(hi, 1.01))
    pc = ax.pcolormesh(x, y, m.T, shading="nearest", cmap="RdBu_r", norm=norm)
    if m.shape[0] > 1 and m.shape[1] > 1 and np.nanmin(m) < 1 < np.nanmax(m):
        ax.contour(x, y, m.T, levels=[1.0], colors="k", linewidths=1.2)
    fig.colorbar(pc, ax=ax, label="max |Floquet multiplier|")
    ax.set_xlabel("heave velocity gain k_v,h [N s/m]")
    ax.set_ylabel("pitch rate gain k_v,p [N m s/rad]")
    ax.set_title(f"Pyragas, tau = T, {float(ds.attrs.get('road_frequency_hz', np.nan)):g} Hz: stable where < 1")
    save_figure(fig, path)
    plt.close(fig)
    return Path(path)


def plot_delay_map(ds, path: str | os.PathLike) -> Path:
    """The Pyragas delay map: max |Floquet multiplier| of the loop's orbit over (kv_pitch, tau / T); points where
    the loop had not settled on a T-periodic orbit (residual > 1e-4) are grey."""
    import numpy as np

    plt = _pyplot()
    from matplotlib.colors import TwoSlopeNorm

    m = ds["max_abs_multiplier"].values.copy()
    m[~(ds["fixed_point_residual"].values <= 1e-4)] = np.nan
    x, y = ds["kv_pitch"].values, ds["tau_periods"].values
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ax.set_facecolor("0.8")
    finite = m[np.isfinite(m)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.5, 1.5)
    pc = ax.pcolormesh(x, y, m.T, shading="nearest", cmap="RdBu_r",
                       norm=TwoSlopeNorm(vcenter=1.0, vmin=min(lo, 0.99), vmax=max(hi, 1.01)))
    fig.colorbar(pc, ax=ax, label="max |Floquet multiplier| (grey: not settled)")
    ax.set_xlabel("pitch rate gain k_v,p [N m s/rad]")
    ax.set_ylabel("delay tau / T [-]")
    ax.set_title(f"Pyragas, {float(ds.attrs.get('road_frequency_hz', np.nan)):g} Hz")
    save_figure(fig, path)
    plt.close(fig)
    return Path(path)


def plot_map(ds, path: str | os.PathLike) -> Path:
    """One panel per quantity of a parameter map: the regime as a categorical map with a legend, the others
    as colour maps with their units."""
    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    from .analysis.classify import LABELS

    plt = _pyplot()
    qs = [q for q in ds.attrs.get("quantities", "").split(",") if q]
    holding = next((q for q in ("dlc_r", "dlc_f") if q in qs), None)
    carpet = "a_w" in qs and holding is not None
    fig, axes = plt.subplots(1, len(qs) + carpet, figsize=(5.8 * (len(qs) + carpet), 4.2), squeeze=False,
                             layout="constrained")
    if carpet:
        _carpet(axes[0][-1], ds, holding)
    x, y = ds["x"].values, ds["y"].values
    xl = f"{ds['x'].attrs.get('key', 'x')} [{ds['x'].attrs.get('units', '')}]"
    yl = f"{ds['y'].attrs.get('key', 'y')} [{ds['y'].attrs.get('units', '')}]"
    for ax, q in zip(axes[0], qs):
        v = ds[q].values
        if q == "validity":  # flag combinations as categories: "valid", "bottoming", "bottoming + lift-off", ...
            from .validity import bits_names

            combos = sorted({int(c) for c in v.ravel() if c >= 0})
            colours = ["#2ca02c"] + list(plt.cm.tab10(np.linspace(0, 1, 10)))
            colours = [colours[0] if c == 0 else colours[1 + k % 10] for k, c in enumerate(combos)]
            m = np.full(v.shape, np.nan)
            for k, c in enumerate(combos):
                m[v == c] = k
            if combos:
                ax.pcolormesh(x, y, m, cmap=ListedColormap(colours), norm=BoundaryNorm(np.arange(-0.5, len(combos)),
                                                                                       len(combos)), shading="nearest")
            ax.legend(handles=[Patch(color=colours[k], label=" + ".join(bits_names(c)) or "valid")
                               for k, c in enumerate(combos)], fontsize=7, loc="upper left",
                      bbox_to_anchor=(1.01, 1.0), framealpha=0.8)
        elif q in ("regime", "dynamics"):
            colours = regime_colours(plt)
            cmap = ListedColormap(colours)
            norm = BoundaryNorm(np.arange(-0.5, len(LABELS) + 0.5), cmap.N)
            m = np.where(v >= 0, v, np.nan).astype(float)
            ax.pcolormesh(x, y, m, cmap=cmap, norm=norm, shading="nearest")
            present = sorted({int(c) for c in v.ravel() if c >= 0})
            ax.legend(handles=[Patch(color=colours[c], label=LABELS[c]) for c in present], fontsize=7,
                      loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.8)
        elif q in ("control_success", "converging"):  # 0/1 flags, -1 not computed yet
            colours = ["#d62728", "#2ca02c"] if q == "control_success" else ["#dddddd", "#ff7f0e"]
            names = ds[q].attrs.get("flag_meanings", "0 1").split()
            m = np.where(v >= 0, v, np.nan).astype(float)
            ax.pcolormesh(x, y, m, cmap=ListedColormap(colours), norm=BoundaryNorm([-0.5, 0.5, 1.5], 2),
                          shading="nearest")
            ax.legend(handles=[Patch(color=colours[1], label=names[1].replace("_", " ")),
                               Patch(color=colours[0], label=names[0].replace("_", " "))],
                      fontsize=7, loc="upper right", framealpha=0.8)
        else:
            pc = ax.pcolormesh(x, y, v, shading="nearest", cmap="viridis")
            fig.colorbar(pc, ax=ax, label=f"{q} [{ds[q].attrs.get('units', '-')}]")
        ctl = ds.attrs.get("controller", "none")
        ax.set_title(q if ctl == "none" else f"{q} ({ctl})")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
    save_figure(fig, path)
    plt.close(fig)
    return Path(path)


def plot_lle_scan(scan, path: str | os.PathLike) -> Path:
    """The largest Lyapunov exponent against forcing frequency, points coloured by regime.
    ``scan``: (frequencies [Hz], exponents [1/s], regime labels)."""
    import numpy as np

    f, lle, labels = scan
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.plot(f, lle, "-", color="0.7", lw=0.8)
    for i, lab in enumerate(sorted(set(labels))):
        sel = np.array([x == lab for x in labels])
        ax.plot(np.asarray(f)[sel], np.asarray(lle)[sel], "o", ms=3, color=f"C{i}", label=lab)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("forcing frequency $f$ [Hz]")
    ax.set_ylabel(r"largest Lyapunov exponent $\lambda_1$ [1/s]")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("Largest exponent against frequency (two-trajectory, each point from rest)", fontsize=9)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_ride(result, path: str | os.PathLike) -> Path:
    """Ride against speed: weighted RMS acceleration (heave at the centre of mass and at the seat), VDV, the
    dynamic load coefficients and the RMS suspension travel, each mean with its 95 % band over the
    realisations (:class:`ridechaos.analysis.ride.RideResult`)."""
    plt = _pyplot()
    v = result.speeds * 3.6
    panels = [(("a_w_heave_m_s2", "heave"), ("a_w_seat_m_s2", "seat")), (("vdv_heave_m_s1_75", "heave"),),
              (("dlc_front", "front"), ("dlc_rear", "rear")), (("travel_rms_front_m", "front"),
                                                               ("travel_rms_rear_m", "rear"))]
    labels = ("a_w [m/s^2] (ISO 2631-1 Wk)", "VDV [m/s^1.75]", "dynamic load coefficient [-]",
              "RMS suspension travel [m]")
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), layout="constrained", sharex=True)
    for ax, keys, lab in zip(axes.ravel(), panels, labels):
        for key, name in keys:
            if key not in result.values:
                continue
            lo, hi = result.band(key)
            ax.plot(v, result.mean(key), marker="o", ms=3, label=name)
            ax.fill_between(v, lo, hi, alpha=0.25)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("speed [km/h]")
    road = result.config.road
    what = f"ISO 8608 class {road.iso_class}" if road.kind == "iso8608" else f"wavelength {road.wavelength:g} m"
    fig.suptitle(f"Ride against speed: {what}, {result.realisations} realisation(s), {result.duration:g} s each "
                 "(bands: 95 % of the mean)", fontsize=10)
    path = save_figure(fig, path)
    plt.close(fig)
    return path


def plot_ride_classes(results: dict, path: str | os.PathLike) -> Path:
    """The report's ride figure: a_w at the seat (with the ISO 2631-1 Annex C comfort thresholds) and the rear
    dynamic load coefficient against speed, one line per ISO 8608 class with its 95 % band."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    for c, r in results.items():
        v = r.speeds * 3.6
        for ax, key in zip(axes, ("a_w_seat_m_s2", "dlc_rear")):
            if key in r.values:
                lo, hi = r.band(key)
                ax.plot(v, r.mean(key), marker="o", ms=3, label=f"class {c}")
                ax.fill_between(v, lo, hi, alpha=0.2)
    from .metrics import COMFORT_BANDS

    for lower, _, name in COMFORT_BANDS[1:]:  # (lower, upper, label): lines at each band's lower bound
        axes[0].axhline(lower, color="0.6", lw=0.6, ls=":")
        axes[0].annotate(name, (1.0, lower), xycoords=("axes fraction", "data"), fontsize=6, ha="right", va="bottom",
                         color="0.4")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("a_w at the seat [m/s^2] (ISO 2631-1 Wk)")
    axes[1].set_ylabel("rear dynamic load coefficient [-]")
    for ax in axes:
        ax.set_xlabel("speed [km/h]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    path = save_figure(fig, path)
    plt.close(fig)
    return path



def _carpet(ax, ds, holding: str) -> None:
    """The passive-suspension trade-off ("carpet plot"): comfort a_w against road holding (a dynamic load
    coefficient), one line per value of each map key (iso-lines of the two design keys)."""
    import numpy as np

    a, d = ds["a_w"].values, ds[holding].values
    x, y = ds["x"].values, ds["y"].values
    xk, yk = ds["x"].attrs.get("key", "x"), ds["y"].attrs.get("key", "y")
    for j in range(x.size):  # constant x key
        ax.plot(a[:, j], d[:, j], color="tab:blue", lw=0.8, marker=".", ms=3)
        ax.annotate(f"{x[j]:.3g}", (a[-1, j], d[-1, j]), fontsize=6, color="tab:blue")
    for i in range(y.size):  # constant y key
        ax.plot(a[i, :], d[i, :], color="tab:orange", lw=0.8)
        ax.annotate(f"{y[i]:.3g}", (a[i, -1], d[i, -1]), fontsize=6, color="tab:orange")
    ax.plot([], [], color="tab:blue", label=f"constant {xk}")
    ax.plot([], [], color="tab:orange", label=f"constant {yk}")
    ax.set_xlabel("a_w at the seat [m/s^2] (comfort)")
    ax.set_ylabel(f"{holding} (road holding)")
    ax.set_title("trade-off: comfort against road holding")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


def plot_carpet(obj, path: str | os.PathLike) -> Path:
    """The carpet of a (spring, damper) ride map (``a_w`` and ``dlc_r``) with named points on it:
    ``obj = (dataset, {name: {"a_w_m_s2": ..., "dlc_rear": ...}})`` (the report's controllers)."""
    ds, points = obj
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.8), layout="constrained")
    _carpet(ax, ds, "dlc_r")
    for name, p in points.items():
        ax.plot(p["a_w_m_s2"], p["dlc_rear"], marker="*", ms=10, ls="", label=name)
    ax.legend(fontsize=7)
    path = save_figure(fig, path)
    plt.close(fig)
    return path

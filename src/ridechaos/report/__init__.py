"""The ``reproduce`` pipeline: the paper's study on the defaults, as files in one folder.

Stages so far: Table 2 (modes), a default simulation, the up/down sweep of
Figure 2 with its jumps, the largest Lyapunov exponent (two methods), a
Poincaré section at a chaotic frequency, chaos control there by the four
controllers (the paper's Figures 4-6 and a metrics table), and the closed-loop
stability and robustness (design eigenvalues beside the paper's, Floquet
multipliers, +8 % mass, the full car, a short Monte Carlo).  Each later
capability adds its stage.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from ..config import Config

__all__ = ["reproduce", "CHAOTIC_FREQUENCY_HZ"]

#: Forcing periods of the default simulation stage.
SIMULATION_PERIODS = 200
#: A chaotic forcing frequency of the default configuration (examples/calibrate_defaults.py: up branch from rest).
CHAOTIC_FREQUENCY_HZ = 4.2
#: The controllers compared in the control stage.
CONTROL_COMPARISON = ("passive", "pyragas", "sliding-delayed", "fuzzy-sliding-delayed")
#: The controllers of the robustness stage and its Monte Carlo size (``ridechaos robustness`` runs 200).
ROBUSTNESS_CONTROLLERS = ("pyragas", "fuzzy-sliding-delayed")
ROBUSTNESS_SAMPLES = 10


def reproduce(cfg: Config, out: str | Path, *, log: Callable[[str], None] = print) -> dict:
    """Run every stage on ``cfg`` and write its outputs into ``out``; returns the summary (also summary.json)."""
    from ..analysis.lyapunov import lyapunov
    from ..analysis.modes import PAPER_TABLE2_HZ, modes
    from ..analysis.poincare import poincare
    from ..analysis.sweep import sweep
    from ..io import atomic_path, write_netcdf
    from ..plots import plot_poincare, plot_simulation, plot_sweep
    from ..simulation import simulate

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stages = 7
    log(f"[1/{stages}] modal analysis (Table 2)")
    m = modes(cfg)
    write_netcdf(m.to_dataset(), out / "modes.nc")
    log("      " + "  ".join(f"{f:.4f}" for f in m.natural_frequencies_hz) + " Hz (paper: "
        + "  ".join(f"{f:.4f}" for f in PAPER_TABLE2_HZ) + ")")
    log(f"[2/{stages}] simulation, {SIMULATION_PERIODS} forcing periods")
    periodic = cfg.road.kind in ("sine", "wavelength")
    run = simulate(cfg, periods=SIMULATION_PERIODS) if periodic else simulate(cfg, duration=10.0)
    write_netcdf(run.to_dataset(), out / "simulation.nc")
    plot_simulation(run, out / "simulation.png")
    log(f"      {'success' if run.success else 'FAILED'}: {run.message}")
    summary = {"modes": m.summary(), "simulation": run.summary()}
    ok = m.success and run.success
    if periodic:
        log(f"[3/{stages}] up/down sweep {cfg.sweep.fmin:g}-{cfg.sweep.fmax:g} ({cfg.sweep.num} values, Figure 2)")
        sw = sweep(cfg)
        write_netcdf(sw.to_dataset(), out / "sweep.nc")
        plot_sweep(sw, out / "sweep.png")
        for j in sw.jumps:
            log(f"      hysteresis [{j.f_low:.4g}, {j.f_high:.4g}]" + ("  (flagged non-physical)" if j.flagged else ""))
        summary["sweep"] = sw.summary()
        chaos_cfg = cfg.replace({"road.frequency": CHAOTIC_FREQUENCY_HZ})
        log(f"[4/{stages}] largest Lyapunov exponent at f = {CHAOTIC_FREQUENCY_HZ} Hz (variational and two-trajectory)")
        var = lyapunov(chaos_cfg, transient_periods=200, periods=1000)
        two = lyapunov(chaos_cfg, transient_periods=200, periods=1000, method="two-trajectory")
        write_netcdf(var.to_dataset(), out / "lyapunov.nc")
        log(f"      variational {var.exponents[0]:+.4f} 1/s [{var.band[0, 0]:+.4f}, {var.band[0, 1]:+.4f}]; "
            f"two-trajectory {two.exponents[0]:+.4f} 1/s")
        summary["lyapunov"] = {"frequency_hz": CHAOTIC_FREQUENCY_HZ, "variational": var.summary(),
                               "two_trajectory": two.summary()}
        log(f"[5/{stages}] Poincaré section at f = {CHAOTIC_FREQUENCY_HZ} Hz (v_b = 0, downward)")
        pc = poincare(chaos_cfg, plane="v_b", level=0.0, direction=-1, transient_periods=200, periods=2000)
        write_netcdf(pc.to_dataset(), out / "poincare.nc")
        plot_poincare(pc, out / "poincare.png")
        summary["poincare"] = pc.summary()
        ok = ok and sw.success and var.success and two.success and pc.success
        log(f"[6/{stages}] chaos control at f = {CHAOTIC_FREQUENCY_HZ} Hz: {', '.join(CONTROL_COMPARISON)}")
        from ..control.closedloop import simulate_controlled
        from ..plots import plot_control_comparison

        runs = [simulate_controlled(chaos_cfg, name) for name in CONTROL_COMPARISON]
        (out / "control").mkdir(exist_ok=True)
        for r in runs:
            write_netcdf(r.to_dataset(), out / "control" / f"{r.controller}.nc")
            m_ = r.metrics
            log(f"      {r.controller:<22} chaos removed {m_['chaos_removed']!s:<5} settling "
                f"{m_.get('settling_time_s', float('nan')):6.2f} s  force RMS {m_['force_rms_n']['front']:7.1f} / "
                f"{m_['force_rms_n']['rear']:7.1f} N")
        plot_control_comparison(runs, out / "control" / "figures_4_6.png")
        summary["control"] = {r.controller: r.metrics for r in runs}
        ok = ok and all(r.success for r in runs)
        summary["stability_robustness"] = _stability_robustness(chaos_cfg, log, stages)
    summary["success"] = bool(ok)
    with atomic_path(out / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2, default=float, allow_nan=True))
    with atomic_path(out / "config.toml") as tmp:
        tmp.write_text(cfg.to_toml())
    log(f"wrote {out}/")
    return summary


def _stability_robustness(cfg: Config, log: Callable[[str], None], stages: int) -> dict:
    """Stage 7: the sliding design's error eigenvalues beside the paper's, the Pyragas orbit's Floquet
    multipliers, and per controller the +8 % mass test, the full car at a 0.1 rad track phase and a short
    Monte Carlo (+-10 %)."""
    from ..control.floquet import controlled_floquet
    from ..control.robustness import robustness
    from ..control.sliding_delayed import PAPER_EIGENVALUES, error_eigenvalues

    log(f"[7/{stages}] closed-loop stability and robustness at f = {cfg.road.frequency:g} Hz")
    eig = error_eigenvalues(cfg)
    fl = controlled_floquet(cfg, "pyragas")
    log("      sliding error eigenvalues " + ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in eig["heave"] + eig["pitch"])
        + " (paper: " + ", ".join(f"{complex(z).real:.3g}{complex(z).imag:+.3g}j" for z in PAPER_EIGENVALUES) + ")")
    log(f"      Pyragas orbit: max |Floquet multiplier| {fl.max_abs:.4f} ({'stable' if fl.stable else 'UNSTABLE'})")
    out = {"sliding_error_eigenvalues": {k: [[z.real, z.imag] for z in v] for k, v in eig.items()},
           "paper_eigenvalues": [[complex(z).real, complex(z).imag] for z in PAPER_EIGENVALUES],
           "pyragas_floquet": fl.summary(), "robustness": {}}
    rcfg = cfg.replace({"robustness.fullcar_phases": "0.1"})
    for name in ROBUSTNESS_CONTROLLERS:
        res = robustness(rcfg, name, samples=ROBUSTNESS_SAMPLES)
        s = res.summary()
        s.pop("cases")
        out["robustness"][name] = s
        full = s["fullcar"][0] if s["fullcar"] else {}
        log(f"      {name:<22} mass x{res.mass_factor:g}: {res.mass['success']!s:<5} full car 0.1 rad: "
            f"{full.get('success')!s:<5} Monte Carlo ({ROBUSTNESS_SAMPLES}): {s['success_rate']:.0%}")
    return out

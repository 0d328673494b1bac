"""Robustness of a controller to plant uncertainty: the controller is designed on the nominal car (its
model terms, target orbit and gains unchanged) and drives a perturbed plant.

* the source paper's test: body mass and pitch inertia +8 % (``robustness.mass_factor``);
* Monte Carlo: every vehicle parameter ([vehicle] except g, and the non-zero [nonlinear]
  coefficients) scaled by an independent factor uniform in [1 - s, 1 + s] (``robustness.spread``),
  ``robustness.samples`` plants drawn from ``numpy.random.default_rng(robustness.seed)``.

A case succeeds when the controlled run completes and removes the chaos (its stroboscopic samples
converge, :func:`ridechaos.metrics.control_metrics`; with ``lle`` also a negative closed-loop largest
Lyapunov exponent).  Each case also records whether its *uncontrolled* part was already periodic
(then the success says little about chaos control), the settling time and the eq.-(14) power.

* unmodeled dynamics: the same controller, one copy per side, on the 7-DOF full car
  (:mod:`ridechaos.control.fullcar_loop`) at each left/right track phase of
  ``robustness.fullcar_phases``; success when the full car's stroboscopic samples converge.

With ``ensemble=True`` (``ridechaos robustness --ensemble``) the Monte Carlo plants run as one controlled
ensemble (:func:`ridechaos.control.ensemble.controlled_ensemble` with ``plants``, in SIMD lanes for a controller
with a lane form) instead of one full run each.  Its verdicts are read from the same stroboscopic samples as the
full runs' by the same criteria; the samples themselves are bit for bit the full runs' only with
``solver.ensemble = "exact"`` and ``solver.trajectory = "exact"`` (otherwise the lanes and the register kernel
round differently: 1e-14 to 1e-13 apart where the control stabilises, so a verdict can differ only for a plant
at the edge of a criterion; none did in 200 plants of Pyragas or of the paper's fuzzy controller).  It measures
no per-step settling time and no power.
Per case it gives instead a settling time at the stroboscopic resolution, ``settling_time_strobe_s`` =
k T, k the first controlled period from which the heave's period error |x_b(t + T) - x_b(t)| at the sampled
instants t = t_on + j T (j >= k) stays <= ``control.settle_tolerance`` (the full run's ``settling_time_s``
tests the same error at every output step, so it can be later by up to the error's excursions between
samples), and the actuator forces' RMS over the last quarter of the controlled stretch
(``force_rms_last_quarter_n``).  The nominal and the +8 % mass cases stay full runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import SCHEMA, Config, ConfigError
from ..metrics import UNDEFINED_REASONS, last_quarter
from .common import in_threads

__all__ = ["PERTURBED_KEYS", "RobustnessResult", "mass_perturbed", "random_plants", "robustness"]

#: The keys the Monte Carlo scales.
PERTURBED_KEYS = tuple(k.dotted for k in SCHEMA if k.section == "vehicle" and k.name != "g") + tuple(
    k.dotted for k in SCHEMA if k.section == "nonlinear" and k.kind is float)


def mass_perturbed(config: Config, factor: float | None = None) -> Config:
    """The plant with body mass and pitch inertia times ``factor`` (default ``robustness.mass_factor``)."""
    f = config.robustness.mass_factor if factor is None else float(factor)
    return config.replace({"vehicle.mb": config.vehicle.mb * f, "vehicle.J": config.vehicle.J * f})


def random_plants(config: Config, n: int, spread: float, seed: int,
                  keys=None) -> tuple[np.ndarray, list[Config]]:
    """(factors (n, len(PERTURBED_KEYS)), the n perturbed plant configurations).  ``keys``: only these of
    PERTURBED_KEYS are scaled, the others' factors set to 1 (the same seed draws the same factors for them)."""
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - spread, 1.0 + spread, size=(n, len(PERTURBED_KEYS)))
    if keys is not None:
        factors[:, [j for j, k in enumerate(PERTURBED_KEYS) if k not in keys]] = 1.0
    plants = [config.replace({k: config[k] * f for k, f in zip(PERTURBED_KEYS, row)}) for row in factors]
    return factors, plants


def study_settings(config: Config, samples=None, spread=None, seed=None, mass_factor=None):
    """(samples, spread, seed, mass_factor): the arguments given, else ``[robustness]``'s; ConfigError for
    samples < 0."""
    r = config.robustness
    samples = r.samples if samples is None else int(samples)
    if samples < 0:
        raise ConfigError(f"--samples: must be >= 0, got {samples}")
    return (samples, r.spread if spread is None else float(spread), r.seed if seed is None else int(seed),
            r.mass_factor if mass_factor is None else float(mass_factor))


def _periodic(s: np.ndarray, tol: float) -> bool:
    """Whether the uncontrolled part's stroboscopic samples s (m, 8) repeat: every increment of their last
    quarter <= tol [m, rad]."""
    q = last_quarter(s.shape[0])
    inc = np.max(np.abs(np.diff(s[-q:], axis=0)), axis=1) if s.shape[0] > q else np.array([math.inf])
    return bool(inc.max() <= tol)


def _verdict(run, lle: float | None) -> dict:
    m = run.metrics
    removed = bool(run.success and m.get("strobe_converged") and (lle is None or lle < 0))
    out = {"success": removed, "run_completed": run.success, "status": run.status.message,
           "uncontrolled_periodic": _periodic(run.strobe_y[run.strobe_t < run.t_on - 1e-12, :8],
                                              run.config.control.settle_tolerance),
           "settling_time_s": m.get("settling_time_s", math.nan),
           "power_paper_eq14_w": m.get("power_paper_eq14_w", {}),
           "force_rms_n": m.get("force_rms_n", {}), "largest_lyapunov_exponent": lle}
    undefined = {}
    if not run.success:
        undefined = {k: f"the run failed: {run.status.message}" for k in ("settling_time_s", "power_paper_eq14_w",
                                                                           "force_rms_n", "largest_lyapunov_exponent")}
    else:
        if not math.isfinite(out["settling_time_s"]):
            undefined["settling_time_s"] = UNDEFINED_REASONS["settling_time_s"]
        if lle is None or not math.isfinite(lle):
            undefined["largest_lyapunov_exponent"] = UNDEFINED_REASONS["largest_lyapunov_exponent"]
    return out | {"undefined": undefined}


@dataclass
class RobustnessResult:
    """Verdicts of one controller: nominal, mass +8 % and the Monte Carlo cases."""

    controller: str
    nominal: dict
    mass: dict
    mass_factor: float
    cases: list
    factors: np.ndarray
    spread: float
    seed: int
    metrics_nominal: dict = field(default_factory=dict)
    metrics_mass: dict = field(default_factory=dict)
    fullcar: list = field(default_factory=list)
    #: an external plant FMU (``robustness --plant``), and the configuration keys scaled in it
    plant: str = ""
    perturbed: list = field(default_factory=list)
    #: how the Monte Carlo ran: "runs" (a full run per plant) or "ensemble" (one controlled ensemble)
    mode: str = "runs"
    #: the ensemble's kernel ("exact" or the lanes, their width and instruction set); "" for "runs"
    kernel: str = ""

    @property
    def success_rate(self) -> float:
        return float(np.mean([c["success"] for c in self.cases])) if self.cases else math.nan

    @property
    def completed(self) -> bool:
        """Whether the nominal and the mass-perturbed runs completed (the verdicts mean something)."""
        return bool(self.nominal["run_completed"] and self.mass["run_completed"])

    def text(self) -> str:
        """The verdicts: nominal, mass-perturbed, each full-car track phase, and the Monte Carlo's success rate."""
        s = self.summary()
        lines = [f"  plant: {self.plant} (scaled in it: {', '.join(self.perturbed) or 'nothing'})"] if self.plant else []
        for label, v in (("nominal", s["nominal"]), (f"mass x{self.mass_factor:g}", s["mass_perturbed"])):
            lines.append(f"  {label:<12} chaos removed: {v['success']!s:<5}  settling {v['settling_time_s']:.2f} s")
        for fcase in s["fullcar"]:
            lines.append(f"  full car, track phase {fcase['track_phase_rad']:.3g} rad: chaos removed: "
                         f"{fcase['success']!s:<5} (uncontrolled periodic: {fcase['uncontrolled_periodic']}, "
                         f"max |roll| {fcase['max_abs_roll_rad']:.4f} rad)")
        if not self.cases:
            lines.append("  Monte Carlo: no plants (--samples 0)")
        else:
            how = f", one ensemble ({self.kernel})" if self.mode == "ensemble" else ""
            lines.append(f"  Monte Carlo: {len(self.cases)} plants (+-{self.spread:.0%}, seed {self.seed}{how}): success "
                         f"rate {s['success_rate']:.1%}; already periodic without control: "
                         f"{s['uncontrolled_periodic_fraction'] or 0:.1%}")
            sens = s["success_correlation"]
            if sens is not None:
                lim = s["success_correlation_threshold"]
                top = [f"{k} (r = {r:+.2f})" for k, r in sens.items() if abs(r) > lim][:3]
                lines.append(f"  Monte Carlo success goes with: {', '.join(top)}" if top else
                             f"  Monte Carlo success: no parameter's factor correlates beyond 2/sqrt(n) = {lim:.2f}")
            if self.mode == "ensemble" and s["settling_time_strobe_s"] is not None:
                lines.append(f"  Monte Carlo settling (stroboscopic, median): {s['settling_time_strobe_s']['median']:.2f} s")
        return "\n".join(lines)

    def sensitivity(self) -> dict | None:
        """Which parameters the success goes with: per scaled parameter, Pearson's r between its factor and the
        0/1 success (the point-biserial correlation), largest |r| first; r < 0: plants with a larger factor fail
        more often.  For r = 0 and n cases, |r| exceeds about 2 / sqrt(n) by chance in 5 % of draws
        (:meth:`summary`'s ``success_correlation_threshold``).  None below 10 cases, or when every case (or
        none) succeeded."""
        ok = np.array([c["success"] for c in self.cases], dtype=float)
        if ok.size < 10 or ok.min() == ok.max():
            return None
        r = {}
        for j, k in enumerate(PERTURBED_KEYS):
            x = self.factors[:, j]
            if np.ptp(x) > 0:
                r[k] = float(np.corrcoef(x, ok)[0, 1])
        return dict(sorted(r.items(), key=lambda kv: -abs(kv[1])))

    def summary(self) -> dict:
        st = np.array([c["settling_time_s"] for c in self.cases if c["success"]], dtype=float)
        pf = np.array([c["power_paper_eq14_w"].get("front", math.nan) for c in self.cases if c["success"]])

        def q(a):
            a = a[np.isfinite(a)]
            return {k: float(v) for k, v in zip(("p5", "median", "p95"), np.percentile(a, [5, 50, 95]))} if a.size \
                else None

        plant = {"plant_fmu": self.plant, "perturbed_keys": self.perturbed} if self.plant else {}
        undefined = {k: "no case removed the chaos with a defined value" for k, v in
                     (("settling_time_s", q(st)), ("power_paper_eq14_w_front", q(pf))) if v is None}
        extra = {}
        if self.mode == "ensemble":
            sst = np.array([c["settling_time_strobe_s"] for c in self.cases if c["success"]], dtype=float)
            extra = {"settling_time_strobe_s": q(sst), "kernel": self.kernel}
            undefined = {"settling_time_s": ENSEMBLE_NO_SETTLING, "power_paper_eq14_w_front": ENSEMBLE_UNMEASURED}
            if extra["settling_time_strobe_s"] is None:
                undefined["settling_time_strobe_s"] = "no case removed the chaos"
        sens = self.sensitivity()
        if sens is None:
            undefined["success_correlation"] = ("fewer than 10 Monte Carlo cases" if len(self.cases) < 10 else
                                                "every case or none removed the chaos")
        return {"controller": self.controller, "mode": self.mode, **extra, "success_rate": self.success_rate,
                "samples": len(self.cases), "success_correlation": sens,
                "success_correlation_threshold": 2.0 / math.sqrt(len(self.cases)) if self.cases else None,
                "spread": self.spread, "seed": self.seed, "nominal": self.nominal,
                "mass_factor": self.mass_factor, "mass_perturbed": self.mass,
                "uncontrolled_periodic_fraction": float(np.mean([c["uncontrolled_periodic"] for c in self.cases]))
                if self.cases else None,
                "settling_time_s": q(st), "power_paper_eq14_w_front": q(pf), "fullcar": self.fullcar,
                "cases": self.cases, **plant, "undefined": undefined}

    def to_dataset(self):
        import json

        import xarray as xr

        n = len(self.cases)
        data = {"factor": (("case", "parameter"), self.factors),
                "success": ("case", np.array([c["success"] for c in self.cases], dtype=np.int8)),
                "uncontrolled_periodic": ("case", np.array([c["uncontrolled_periodic"] for c in self.cases],
                                                           dtype=np.int8)),
                "failed": ("case", np.array([not c["run_completed"] for c in self.cases], dtype=np.int8),
                           {"long_name": "the controlled run failed (1)"}),
                "settling_time_s": ("case", np.array([c["settling_time_s"] for c in self.cases], float),
                                    {"units": "s", "ancillary_variables": "failed",
                                     "nan_meaning": ENSEMBLE_NO_SETTLING if self.mode == "ensemble" else
                                     "the case never settled (period error above control.settle_tolerance to "
                                     "the end), or its run failed"})}
        for side in ("front", "rear"):
            data[f"power_paper_eq14_{side}"] = ("case", np.array(
                [c["power_paper_eq14_w"].get(side, math.nan) for c in self.cases], float),
                {"units": "W", "ancillary_variables": "failed"} | (
                    {"nan_meaning": ENSEMBLE_UNMEASURED} if self.mode == "ensemble" else {}))
        if self.mode == "ensemble":
            data["settling_time_strobe_s"] = ("case", np.array([c["settling_time_strobe_s"] for c in self.cases], float),
                                              {"units": "s", "ancillary_variables": "failed",
                                               "long_name": "settling time at the stroboscopic resolution (k T)",
                                               "nan_meaning": "the samples never settled, or the run failed"})
            for j, side in enumerate(("front", "rear")):
                data[f"force_rms_last_quarter_{side}"] = ("case", np.array(
                    [c["force_rms_last_quarter_n"].get(side, math.nan) for c in self.cases], float),
                    {"units": "N", "ancillary_variables": "failed",
                     "long_name": "actuator force RMS over the last quarter of the controlled stretch"})
        return xr.Dataset(data, coords={"case": np.arange(n), "parameter": list(PERTURBED_KEYS)},
                          attrs={"controller": self.controller, "success_rate": self.success_rate,
                                 "spread": self.spread, "seed": self.seed, "mass_factor": self.mass_factor,
                                 "plant_fmu": self.plant, "perturbed_keys": " ".join(self.perturbed),
                                 "monte_carlo_mode": self.mode, "ensemble_kernel": self.kernel,
                                 "success_correlation_json": json.dumps(self.sensitivity()),
                                 "nominal_json": json.dumps(self.nominal, default=float),
                                 "mass_perturbed_json": json.dumps(self.mass, default=float)})


#: plants per controlled-ensemble call of the ensemble Monte Carlo (the progress is reported after each)
ENSEMBLE_CHUNK = 256

#: why an ensemble Monte Carlo case has no power or force RMS over the controlled stretch
ENSEMBLE_UNMEASURED = ("not measured by the ensemble Monte Carlo (robustness --ensemble): it keeps stroboscopic "
                       "samples and last-quarter statistics only")
#: why it has no per-step settling time
ENSEMBLE_NO_SETTLING = ENSEMBLE_UNMEASURED + "; settling_time_strobe_s is its settling time at the stroboscopic resolution"


def strobe_settling(x: np.ndarray, tol: float, period: float) -> float:
    """The settling time at the stroboscopic resolution [s]: k T for the first k from which every period error
    |x_j+1 - x_j| (j >= k) of the controlled samples ``x`` (m,) [m], x_0 at the switch-on, is <= tol [m]; NaN when
    the last error is above tol (or NaN)."""
    inc = np.abs(np.diff(x))
    if inc.size == 0 or not inc[-1] <= tol:
        return math.nan
    bad = np.nonzero(~(inc <= tol))[0]
    return float((bad[-1] + 1 if bad.size else 0) * period)


def check_ensemble(config: Config, lle: bool) -> None:
    """ConfigError, before any run, where the ensemble Monte Carlo does not apply: with ``lle``, a switch-on
    inside a period, another method than rk4, fewer than 1 uncontrolled or 4 controlled periods, a road without
    a period (what :func:`ridechaos.control.ensemble.controlled_ensemble` refuses)."""
    from ..models.halfcar import HalfCar

    c = config.control
    if lle:
        raise ConfigError("--lle: not with --ensemble (the ensemble estimates no exponent)")
    if c.on_phase != 0.0:
        raise ConfigError("--ensemble: needs control.on_phase = 0 (the ensemble switches on at a period's start)")
    if config.solver.method != "rk4":
        raise ConfigError(f"solver.method: --ensemble runs the fixed-step rk4 kernel, got {config.solver.method}")
    if c.on_periods < 1 or c.periods < 4:
        raise ConfigError(f"control.on_periods, control.periods: --ensemble needs >= 1 and >= 4, got {c.on_periods}, "
                          f"{c.periods}")
    if HalfCar.from_config(config).road.period is None:
        raise ConfigError(f"road.kind: --ensemble needs a periodic road (sine or wavelength), got {config.road.kind}")


def _ensemble_cases(config: Config, name: str, plants: list[dict],
                    workers: int | None = None) -> tuple[list[dict], str]:
    """The Monte Carlo's cases as one controlled ensemble (module docstring): their verdicts and the kernel."""
    from .ensemble import controlled_ensemble
    from ..integrate.rk import _message
    from ..models.halfcar import HalfCar

    c = config.control
    res = controlled_ensemble(config, name, [{}] * len(plants), on_periods=c.on_periods, periods=c.periods,
                              plants=plants, workers=workers)
    T = HalfCar.from_config(config).road.period  # 1 / road.frequency, or v / wavelength
    iu = [res.names.index(k) for k in ("u_f", "u_r")]
    tol = c.settle_tolerance
    cases = []
    for i, code in enumerate(res.codes):
        ok = bool(code == 0)
        out = {"success": bool(res.converged[i]), "run_completed": ok, "status": _message(int(code)),
               "uncontrolled_periodic": _periodic(res.strobe[i, :c.on_periods], tol),
               "settling_time_s": math.nan, "power_paper_eq14_w": {}, "force_rms_n": {},
               "settling_time_strobe_s": strobe_settling(res.strobe[i, c.on_periods:, 0], tol, T) if ok else math.nan,
               "force_rms_last_quarter_n": {s: float(res.rms[i, j]) for s, j in zip(("front", "rear"), iu)} if ok
               else {}, "largest_lyapunov_exponent": None}
        undefined = {k: ENSEMBLE_UNMEASURED for k in ("power_paper_eq14_w", "force_rms_n")}
        undefined["settling_time_s"] = ENSEMBLE_NO_SETTLING
        undefined["largest_lyapunov_exponent"] = "not estimated by the ensemble Monte Carlo (no --lle with --ensemble)"
        if not ok:
            undefined |= {k: f"the run failed: {out['status']}" for k in ("settling_time_strobe_s",
                                                                          "force_rms_last_quarter_n")}
        elif not math.isfinite(out["settling_time_strobe_s"]):
            undefined["settling_time_strobe_s"] = "the stroboscopic samples never settled"
        cases.append(out | {"undefined": undefined})
    return cases, res.kernel


def robustness(config: Config, controller: str | None = None, *, samples: int | None = None,
               spread: float | None = None, seed: int | None = None, mass_factor: float | None = None,
               lle: bool = False, fullcar: bool = True, progress=None, workers: int | None = None,
               ensemble: bool = False) -> RobustnessResult:
    """Run ``controller`` (default ``control.kind``) on the nominal plant, the +8 % mass plant and
    ``samples`` random plants; ``progress(done, total)`` is called after each run.  The cases run on
    ``workers`` threads (default: numba's thread count, ``NUMBA_NUM_THREADS``), the same results for any
    count.  ``ensemble``: the random plants as one controlled ensemble (module docstring; not with ``lle``)."""
    from .closedloop import closed_loop_lle, simulate_controlled

    r = config.robustness
    samples, spread, seed, mass_factor = study_settings(config, samples, spread, seed, mass_factor)
    name = config.control.kind if controller is None else controller
    factors, plants = random_plants(config, samples, spread, seed)
    from . import plugin
    from .fullcar_loop import simulate_fullcar_controlled

    try:
        phases = [float(x) for x in r.fullcar_phases.replace(",", " ").split()] if fullcar else []
    except ValueError:
        raise ConfigError(f"robustness.fullcar_phases: expected numbers [rad], got {r.fullcar_phases!r}") from None
    if not plugin.get(name).decl.fullcar:
        phases = []
    if ensemble:
        check_ensemble(config, lle)
    total = samples + 2 + len(phases)
    if workers is None:
        import numba

        workers = numba.get_num_threads()
    count = [0]

    def done():
        count[0] += 1
        if progress is not None:
            progress(count[0], total)

    def case(plant):
        run = simulate_controlled(config, name, plant=plant)
        ex = closed_loop_lle(config, name, plant=plant) if lle and run.success else None
        return _verdict(run, ex), run.metrics

    def fullcar_case(ph):
        fr = simulate_fullcar_controlled(config, name, plant=config.replace({"fullcar.track_phase": ph}))
        passive = simulate_fullcar_controlled(config, "passive", plant=config.replace({"fullcar.track_phase": ph}))
        return fr.summary() | {"track_phase_rad": ph, "uncontrolled_periodic": passive.chaos_removed}

    kernel = ""
    if ensemble:
        res = in_threads(case, [None, mass_perturbed(config, mass_factor)], workers, done)
        cases = []
        updates = [{k: config[k] * f for k, f in zip(PERTURBED_KEYS, row)} for row in factors]
        for i0 in range(0, samples, ENSEMBLE_CHUNK):  # a member does not depend on its block (tests/test_lanes.py)
            part, kernel = _ensemble_cases(config, name, updates[i0:i0 + ENSEMBLE_CHUNK], workers)
            cases += part
            count[0] += len(part) - 1
            done()
    else:
        res = in_threads(case, [None, mass_perturbed(config, mass_factor)] + plants, workers, done)
        cases = [r[0] for r in res[2:]]
    out = [r[0] for r in res]
    metrics = [r[1] for r in res]
    full = in_threads(fullcar_case, phases, workers, done)
    return RobustnessResult(name, out[0], out[1], mass_factor, cases, factors, spread, seed, metrics[0], metrics[1],
                            full, mode="ensemble" if ensemble else "runs", kernel=kernel)

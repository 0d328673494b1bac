"""Configuration: the one place that names every parameter, its SI unit, default and check.

A configuration is a TOML file with the sections ``[vehicle]``, ``[nonlinear]``,
``[road]`` and ``[solver]``.  :data:`SCHEMA` lists every key; ``ridechaos config``
prints the complete default file with units as comments.  Loading validates
every value and raises :class:`ConfigError`, whose message is one line naming
the offending key.

The vehicle defaults are Table 1 of the source paper (see docs/paper-notes.md).
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
import operator
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Iterable, Mapping

from . import registry
from .errors import ConfigError

__all__ = [
    "SCHEMA",
    "Config",
    "ConfigError",
    "Key",
    "default_config",
    "load_config",
    "parse_set",
]




@dataclass(frozen=True)
class Key:
    """One configuration key.

    Attributes
    ----------
    section, name : str
        TOML table and key.
    kind : type
        ``float``, ``int`` or ``str``.
    default : float | int | str
        Default value (Table 1 for the vehicle).
    unit : str
        SI unit, ``"-"`` for dimensionless, ``""`` for text.
    doc : str
        One-line description printed by ``ridechaos config``.
    check : callable or None
        ``check(value) -> str | None`` returning an error message or None.
    choices : tuple of str
        Allowed values of a text key (empty: any text).
    reader : callable or None
        A *file key* (text: a path, ``""`` for none): ``reader(dotted, path, data) -> (content, sha256)``
        validates the file's bytes and returns its parsed content with the SHA-256 (hex) of that content.
        The path is made absolute when the key is set (relative: against the folder of the TOML file it
        came from, see :func:`load_config`, else against the current directory); the file is read once,
        when the key is set, and the :class:`Config` keeps the content (:meth:`Config.file_content`) and
        its SHA-256, which enters :meth:`Config.digest`.
    """

    section: str
    name: str
    kind: type
    default: Any
    unit: str
    doc: str
    check: Callable[[Any], str | None] | None = None
    choices: tuple[str, ...] = ()
    reader: Callable[[str, str, bytes], tuple[Any, str]] | None = None

    @property
    def dotted(self) -> str:
        return f"{self.section}.{self.name}"


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonnegative(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


def _at_least(n: int) -> Callable[[int], str | None]:
    def check(v: int) -> str | None:
        return None if v >= n else f"must be >= {n}"

    return check


def _unit_interval(v: float) -> str | None:
    return None if 0 <= v <= 1 else "must lie in [0, 1]"


def _tolerance(v: float) -> str | None:
    return None if 0 < v < 1 else "must lie in (0, 1)"


# --- file keys -----------------------------------------------------------------

#: Largest number of knots of a stop force-deflection table (``stops.curve_file``): the size of its fixed block
#: in the half car's packed parameters (``models/halfcar.py``, ``P_SX`` and ``P_SCOEF``).
STOP_CURVE_MAX_KNOTS = 64
#: Largest penetration [m] a stop table may give: larger values are taken for millimetres (Adams/Car ``.bum``).
STOP_CURVE_MAX_PENETRATION = 1.0
#: Largest file size [bytes] a file key reads.
_FILE_MAX_BYTES = 1 << 20


def _read_stop_curve(where: str, path: str, data: bytes) -> tuple[Any, str]:
    """Parse and check a stop's force-deflection table: CSV of penetration [m], force [N].

    Two numeric columns per row; ``#`` starts a comment; blank lines are skipped; the first non-comment
    line may be a header (it is skipped when it is not two numbers).  Checks: >= 2 rows, at most
    :data:`STOP_CURVE_MAX_KNOTS` knots, finite values, no negative values, penetrations strictly increasing
    and <= :data:`STOP_CURVE_MAX_PENETRATION`, forces non-decreasing (a stop's elastic force is monotone), and
    zero force at zero penetration (no jump at contact).  A table whose first penetration is > 0 gets the
    knot (0, 0) in front.  Returns the (n, 2) float64 table (read-only) and the SHA-256 of its bytes.
    """
    import numpy as np

    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: {path!r} is not UTF-8 text") from None
    rows: list[tuple[float, float]] = []
    first = True
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            values = None
        if values is None or len(values) != 2:
            if first and values is None:  # the optional header
                first = False
                continue
            raise ConfigError(f"{where}: line {lineno} of {path!r} is not two numbers (penetration_m, force_n): "
                              f"{line[:60]!r}")
        first = False
        rows.append((values[0], values[1]))
        if len(rows) > STOP_CURVE_MAX_KNOTS:
            raise ConfigError(f"{where}: {path!r} has more than {STOP_CURVE_MAX_KNOTS} rows (the packed table's "
                              "size)")
    if len(rows) < 2:
        raise ConfigError(f"{where}: {path!r} has {len(rows)} row(s), expected >= 2 (penetration_m, force_n)")
    t = np.array(rows, dtype=np.float64)
    x, f = t[:, 0], t[:, 1]
    if not np.all(np.isfinite(t)):
        raise ConfigError(f"{where}: {path!r} contains non-finite values")
    if np.any(t < 0):
        raise ConfigError(f"{where}: {path!r} contains negative values (penetrations and forces are >= 0)")
    if np.any(np.diff(x) <= 0):
        raise ConfigError(f"{where}: penetrations in {path!r} must be strictly increasing")
    if x[-1] > STOP_CURVE_MAX_PENETRATION:
        raise ConfigError(f"{where}: penetration {x[-1]:.6g} in {path!r} exceeds {STOP_CURVE_MAX_PENETRATION:g} m "
                          "(the table is in metres, not millimetres)")
    if np.any(np.diff(f) < 0):
        raise ConfigError(f"{where}: forces in {path!r} must be non-decreasing (a stop's elastic force is monotone)")
    if x[0] == 0.0 and f[0] != 0.0:
        raise ConfigError(f"{where}: the force at zero penetration in {path!r} must be 0 (no jump at contact), "
                          f"got {f[0]:.6g} N")
    if x[0] > 0.0:  # the stop starts from (0, 0)
        if len(rows) == STOP_CURVE_MAX_KNOTS:
            raise ConfigError(f"{where}: {path!r} has {STOP_CURVE_MAX_KNOTS} rows and needs the knot (0, 0) in "
                              f"front: at most {STOP_CURVE_MAX_KNOTS - 1} rows without it")
        t = np.vstack([np.zeros((1, 2)), t])
    t = np.ascontiguousarray(t)
    t.setflags(write=False)
    return t, hashlib.sha256(t.tobytes()).hexdigest()


def _read_file(key: Key, path: str) -> tuple[Any, str]:
    """Read a file key's file (a regular file of at most 1 MiB) and parse it with the key's reader."""
    where = key.dotted
    p = Path(path)
    try:
        exists, regular = p.exists(), p.is_file()
        if regular:
            with p.open("rb") as fh:
                data = fh.read(_FILE_MAX_BYTES + 1)
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte, no permission, an I/O error
        raise ConfigError(f"{where}: cannot read {path!r} ({type(exc).__name__})") from None
    if not exists:
        raise ConfigError(f"{where}: no such file {path!r}")
    if not regular:
        raise ConfigError(f"{where}: {path!r} is not a regular file")
    if len(data) > _FILE_MAX_BYTES:
        raise ConfigError(f"{where}: {path!r} is larger than {_FILE_MAX_BYTES >> 20} MiB")
    return key.reader(where, path, data)


_K = Key
#: Every configuration key, in the order ``ridechaos config`` prints them.
SCHEMA: tuple[Key, ...] = (
    # --- [vehicle]: the paper's Table 1 -----------------------------------
    _K("vehicle", "mb", float, 1180.0, "kg", "body (sprung) mass M_b", _positive),
    _K("vehicle", "J", float, 633.6, "kg m^2", "body pitch moment of inertia J", _positive),
    _K("vehicle", "mf", float, 50.0, "kg", "front unsprung mass M_f", _positive),
    _K("vehicle", "mr", float, 45.0, "kg", "rear unsprung mass M_r", _positive),
    _K("vehicle", "kf2", float, 36952.0, "N/m", "front suspension linear stiffness K_f2", _positive),
    _K("vehicle", "kr2", float, 30130.0, "N/m", "rear suspension linear stiffness K_r2", _positive),
    _K("vehicle", "kf1", float, 140000.0, "N/m", "front tire linear stiffness K_f1", _positive),
    _K("vehicle", "kr1", float, 140000.0, "N/m", "rear tire linear stiffness K_r1", _positive),
    _K("vehicle", "cf2", float, 500.0, "N s/m", "front suspension linear damping C_f2", _nonnegative),
    _K("vehicle", "cr2", float, 360.0, "N s/m", "rear suspension linear damping C_r2", _nonnegative),
    _K("vehicle", "cf1", float, 10.0, "N s/m", "front tire damping C_f1", _nonnegative),
    _K("vehicle", "cr1", float, 10.0, "N s/m", "rear tire damping C_r1", _nonnegative),
    _K("vehicle", "lf", float, 1.123, "m", "centre of mass to front axle l_f", _positive),
    _K("vehicle", "lr", float, 1.377, "m", "centre of mass to rear axle l_r", _positive),
    _K("vehicle", "g", float, 9.81, "m/s^2", "gravitational acceleration", _nonnegative),
    # --- [nonlinear]: not given by the paper (assumptions) ----------------
    _K("nonlinear", "kf2_cubic", float, 3e5, "N/m^3",
       "front suspension cubic stiffness K_f2,3 (F = K X + K3 X^3); assumed, see docs/paper-notes.md"),
    _K("nonlinear", "kr2_cubic", float, 3e5, "N/m^3", "rear suspension cubic stiffness K_r2,3; assumed"),
    _K("nonlinear", "cf2_cubic", float, 0.0, "N s^3/m^3", "front suspension cubic damping C_f2,3 (F = C V + C3 V^3)"),
    _K("nonlinear", "cr2_cubic", float, 0.0, "N s^3/m^3", "rear suspension cubic damping C_r2,3"),
    _K("nonlinear", "kf1_cubic", float, 0.0, "N/m^3", "front tire cubic stiffness"),
    _K("nonlinear", "kr1_cubic", float, 0.0, "N/m^3", "rear tire cubic stiffness"),
    _K(
        "nonlinear", "tire_contact", str, "unilateral", "",
        "unilateral (contact force clipped at 0: lift-off; assumed) or bilateral (the tire may pull)",
        choices=("bilateral", "unilateral"),
    ),
    # --- [road] ------------------------------------------------------------
    _K(
        "road", "kind", str, "sine", "",
        " | ".join(registry.roads()),
        choices=tuple(registry.roads()),
    ),
    _K("road", "amplitude", float, 0.08, "m", "sine/wavelength: road amplitude A", _nonnegative),
    _K("road", "frequency", float, 2.5, "Hz", "sine: forcing frequency f", _positive),
    _K("road", "phase", float, math.pi / 9, "rad", "sine: rear-minus-front phase alpha (X_rd = A sin(2 pi f t + alpha))"),
    _K("road", "wavelength", float, 3.339, "m", "wavelength: road wavelength lambda (f = v / lambda)", _positive),
    _K("road", "speed", float, 10.0, "m/s", "wavelength/iso8608/bump: vehicle speed v", _positive),
    _K(
        "road", "iso_class", str, "C", "", "iso8608: road class A (best) .. H (worst)",
        choices=tuple("ABCDEFGH"),
    ),
    _K("road", "seed", int, 0, "-", "iso8608: random seed of the phases", _nonnegative),
    _K("road", "n_min", float, 0.011, "cycles/m", "iso8608: lowest spatial frequency", _positive),
    _K("road", "n_max", float, 2.83, "cycles/m", "iso8608: highest spatial frequency", _positive),
    _K("road", "n_waves", int, 400, "-", "iso8608: number of harmonics in the superposition", _at_least(1)),
    _K("road", "length", float, 1000.0, "m", "iso8608: profile length (held flat beyond)", _positive),
    _K("road", "bump_height", float, 0.1, "m", "bump: height of the cosine bump", _nonnegative),
    _K("road", "bump_length", float, 0.5, "m", "bump: length of the cosine bump", _positive),
    _K("road", "bump_start", float, 5.0, "m", "bump: distance from the front wheel to the bump at t = 0", _nonnegative),
    _K("road", "table_file", str, "", "", "table: CSV with columns time_s, front_m[, rear_m]"),
    _K("road", "table_delay", float, 0.0, "s", "table: rear delay when the CSV has no rear column", _nonnegative),
    # --- [solver] ----------------------------------------------------------
    _K("solver", "method", str, "rk4", "", "rk4 (fixed step, the paper) | dopri5 (adaptive 5(4))", choices=("rk4", "dopri5")),
    _K("solver", "steps_per_period", int, 400, "-", "rk4 on a periodic road: steps per forcing period", _at_least(4)),
    _K("solver", "dt", float, 1e-3, "s", "rk4 on a non-periodic road: step size", _positive),
    _K("solver", "step_control", str, "standard", "",
       "dopri5: step-size controller, standard (Hairer's I controller) | pi (the PI controller of Hairer's DOPRI5)",
       choices=("standard", "pi")),
    _K("solver", "rtol", float, 1e-8, "-", "dopri5: relative tolerance", _tolerance),
    _K("solver", "atol", float, 1e-10, "-", "dopri5: absolute tolerance", _positive),
    _K("solver", "max_steps", int, 100_000_000, "-", "dopri5: step limit of one run", _at_least(1)),
    _K("solver", "ensemble", str, "lanes", "",
       "kernel of the batched runs (map, exponent map, the report's scans): lanes (members in SIMD lanes, "
       "within 1e-12 of exact on regular members) | exact (the scalar reference, bit for bit with simulate on "
       "solver.trajectory = exact)",
       choices=("lanes", "exact")),
    _K("solver", "trajectory", str, "fast", "",
       "kernel of one rk4 trajectory of the half car (simulate, sweep, bifurcation; control with a register "
       "law: pyragas): fast (state in registers, "
       "FMA, inline sincos: within 1e-12 of exact on regular runs) | exact (the scalar reference, bit for bit "
       "with the C reference loop, the FMU and ensembles on solver.ensemble = exact)", choices=("fast", "exact")),
    _K("solver", "divergence_bound", float, 1e3, "m or rad", "a run stops when any |state| exceeds this", _positive),
    # --- [sweep]: forcing-frequency (or any key) sweeps --------------------
    _K("sweep", "param", str, "road.frequency", "", "the swept configuration key (any numeric key)"),
    _K("sweep", "fmin", float, 1.0, "unit of param", "lower end of the swept range (Hz for road.frequency)"),
    _K("sweep", "fmax", float, 6.0, "unit of param", "upper end of the swept range"),
    _K("sweep", "num", int, 201, "-", "number of values, evenly spaced", _at_least(2)),
    _K("sweep", "transient_periods", int, 60, "-", "forcing periods dropped at each value", _at_least(0)),
    _K("sweep", "record_periods", int, 40, "-", "forcing periods measured at each value", _at_least(1)),
    _K("sweep", "jump_tolerance", float, 0.05, "-",
       "up and down branches differ when |up - down| exceeds this fraction of the variable's range", _tolerance),
    # --- [control]: the active suspension's chaos controller --------------
    _K("control", "kind", str, "fuzzy-sliding-delayed", "", " | ".join(registry.controllers()),
       choices=tuple(registry.controllers())),
    _K("control", "on_phase", float, 0.0, "rad",
       "switch-on phase within the forcing period: t_on = (on_periods + on_phase / 2 pi) T, on the step grid",
       lambda v: None if 0 <= v < 2 * math.pi else "must lie in [0, 2 pi)"),
    _K("control", "on_periods", int, 100, "-", "forcing periods of uncontrolled motion before the switch-on",
       _at_least(0)),
    _K("control", "periods", int, 200, "-", "forcing periods with the controller on", _at_least(1)),
    _K("control", "tau", float, 0.0, "s", "feedback delay tau; 0: the forcing period T", _nonnegative),
    _K("control", "history", str, "uncontrolled", "",
       "the delayed state before the switch-on: uncontrolled (the run so far) or constant (history_state)",
       choices=("uncontrolled", "constant")),
    _K("control", "history_state", str, "", "",
       "history = constant: 8 numbers x_b theta x_f x_r v_b omega v_f v_r [SI, from the static equilibrium]; "
       "empty: the state at the switch-on"),
    _K("control", "output_stride", int, 4, "-", "keep every n-th solver step of the controlled run", _at_least(1)),
    _K("control", "force_limit", float, 0.0, "N", "actuator saturation |u| <= F_max, every controller; 0: none",
       _nonnegative),
    _K("control", "actuator_bandwidth", float, 0.0, "Hz",
       "actuator first-order lag of corner frequency f_a (tau_a = 1 / (2 pi f_a)), every controller; 0: ideal",
       _nonnegative),
    _K("control", "noise_position", float, 0.0, "m",
       "full-car loop: sensor noise std on the measured positions (m) and pitch (rad); 0: none", _nonnegative),
    _K("control", "noise_velocity", float, 0.0, "m/s",
       "full-car loop: sensor noise std on the measured rates (m/s, rad/s); 0: none", _nonnegative),
    _K("control", "noise_seed", int, 0, "-", "full-car loop: seed of the sensor noise", _at_least(0)),
    _K("control", "settle_tolerance", float, 1e-3, "m",
       "metrics: the error |x_b(t) - x_b(t - T)| counts as settled below this", _positive),
    # --- [fullcar]: the 7-DOF plant (models/fullcar.py); assumed values -----
    _K("fullcar", "track_front", float, 1.52, "m", "front track width (assumed: a mid-size saloon)", _positive),
    _K("fullcar", "track_rear", float, 1.52, "m", "rear track width (assumed)", _positive),
    _K("fullcar", "roll_inertia", float, 460.0, "kg m^2", "body roll moment of inertia I_x (assumed)", _positive),
    _K("fullcar", "track_phase", float, 0.0, "rad",
       "right track = left track shifted by this phase of the forcing period (periodic roads)"),
    # --- [robustness]: plant uncertainty (`ridechaos robustness`) ---------
    _K("robustness", "mass_factor", float, 1.08, "-", "body mass and pitch inertia factor of the paper's test",
       _positive),
    _K("robustness", "samples", int, 200, "-", "Monte Carlo plants", _at_least(0)),
    _K("robustness", "spread", float, 0.1, "-", "Monte Carlo: each parameter times U(1 - s, 1 + s)",
       _tolerance),
    _K("robustness", "seed", int, 0, "-", "Monte Carlo: seed of numpy's default_rng", _at_least(0)),
    _K("robustness", "fullcar_phases", str, "0 0.1 0.5 1.5 3.14159", "rad",
       "unmodeled dynamics: left/right track phases of the full-car cases (empty: none)"),
    # --- [stops]: bump (jounce) and rebound stops, both suspensions -------
    _K("stops", "enabled", bool, False, "", "bump and rebound stops on both suspensions (false: the paper's model)"),
    _K("stops", "jounce_clearance", float, 0.05, "m", "compression from static before the bump stop engages",
       _positive),
    _K("stops", "rebound_clearance", float, 0.10, "m", "extension from static before the rebound stop engages",
       _positive),
    _K("stops", "stiffness", float, 1.0e7, "N/m^e", "elastic stop force k_s p^e at penetration p", _positive),
    _K("stops", "exponent", float, 2.0, "-", "e >= 1 of the elastic stop force (1: linear, > 1 progressive)",
       lambda v: None if 1.0 <= v <= 10.0 else "must lie in [1, 10]"),
    _K("stops", "damping", float, 2000.0, "N s/m", "c_max of the stop damping c(p) dp/dt", _nonnegative),
    _K("stops", "damping_depth", float, 0.01, "m", "penetration at which c(p) reaches c_max (cubic ramp from 0)",
       _positive),
    _K("stops", "curve_file", str, "", "",
       "CSV penetration_m, force_n (per axle) for the elastic stop force instead of k_s p^e, interpolated by "
       "PCHIP, linear beyond its last row; relative to the TOML file's folder; empty: the power law",
       reader=_read_stop_curve),
    # --- [ride]: where and against what ride is measured ------------------
    _K("ride", "seat_position", float, 0.0, "m",
       "longitudinal position of the seat point forward of the centre of mass (0: at it; the front axle is at l_f)"),
    _K("ride", "travel_available", float, 0.15, "m", "usable suspension travel from static, each way, for the "
       "travel ratios", _positive),
    _K("ride", "duration", float, 60.0, "s", "map ride quantities: seconds of road per point", _positive),
    _K("ride", "transient", float, 10.0, "s",
       "map ride quantities: seconds discarded first (the car's and the weighting filters' start-up)", _nonnegative),
    _K("ride", "min_load_fraction", float, 0.1, "-",
       "road holding: a tire load below this fraction of its static load counts as a low-load instant",
       _unit_interval),
    # --- [validity]: where the model stops being physical ----------------
    _K("validity", "theta_max", float, 0.35, "rad", "largest physically valid |pitch|", _positive),
    _K("validity", "suspension_travel", float, 0.15, "m", "largest valid |suspension deflection| from static",
       _positive),
    _K("validity", "bottoming_load_factor", float, 3.0, "-",
       "bottoming: a stop force above this many static suspension loads (with stops)", _positive),
    _K("validity", "liftoff_fraction", float, 0.05, "-",
       "largest valid fraction of the time a (unilateral) tire is off the road", _unit_interval),
    _K("validity", "tire_load_factor", float, 3.0, "-", "largest valid tire load, in static tire loads",
       _positive),
)

_CHECKS = {"positive": _positive, "nonnegative": _nonnegative, "unit_interval": _unit_interval, "tolerance": _tolerance}
_KINDS = {"float": float, "int": int, "str": str, "bool": bool}


def _declared(section: str, spec: tuple) -> Key:
    """A key a plug-in file declares (:mod:`ridechaos.registry`): (name, kind, default, unit, doc[, check[,
    choices]])."""
    name, kind, default, unit, doc = spec[:5]
    check = spec[5] if len(spec) > 5 else None
    fn = _at_least(int(check.split()[1])) if isinstance(check, str) and check.startswith("at_least ") else \
        _CHECKS.get(check)
    return Key(section, name, _KINDS[kind], default, unit, doc, fn, tuple(spec[6]) if len(spec) > 6 else ())


def _with_declared(keys: tuple[Key, ...]) -> tuple[Key, ...]:
    """The schema with every plug-in's declared keys after its section's own, in declared order; a name
    declared twice (or colliding with a built-in key) is an error of the plug-in."""
    out = list(keys)
    seen = {k.dotted for k in out}
    for section, decl in [*(("road", d) for d in registry.roads().values()),
                          *(("control", d) for d in registry.controllers().values())]:
        at = max(i for i, k in enumerate(out) if k.section == section) + 1
        for spec in decl.keys:
            k = _declared(section, spec)
            if k.dotted in seen:
                raise ValueError(f"{decl.module}: key {k.dotted} is declared twice")
            seen.add(k.dotted)
            out.insert(at, k)
            at += 1
    return tuple(out)


SCHEMA = _with_declared(SCHEMA)

_BY_DOTTED: dict[str, Key] = {k.dotted: k for k in SCHEMA}
SECTIONS: tuple[str, ...] = tuple(dict.fromkeys(k.section for k in SCHEMA))
_SECTION_KEYS: dict[str, tuple[tuple[str, str], ...]] = {
    s: tuple((k.name, k.dotted) for k in SCHEMA if k.section == s) for s in SECTIONS}
_DEFAULTS: dict[str, Any] = {k.dotted: k.default for k in SCHEMA}


# --- value parsing -----------------------------------------------------------

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_CONSTS = {"pi": math.pi, "e": math.e}


def _eval_number(text: str) -> float:
    """Evaluate a number or a small arithmetic expression (``pi/9``, ``3e5``, ``12.92/3.6``)."""

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in _CONSTS:
            return _CONSTS[node.id]
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError(text)

    try:
        return float(ev(ast.parse(text.strip(), mode="eval")))
    except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, TypeError, RecursionError):
        # float() accepts 'inf' and 'nan', which the finiteness check then rejects by name
        return float(text)


#: Largest values of integer keys (counts beyond them cannot run); other counts 1e9, seeds 2^63 - 1.
_INT_MAX = {"solver.steps_per_period": 10**7, "road.n_waves": 10**6, "control.fuzzy_universe": 10**5}


def _coerce(key: Key, value: Any, *, from_text: bool) -> Any:
    """Convert ``value`` to the key's type or raise ConfigError."""
    where = key.dotted
    if key.kind is bool:
        if from_text:
            text = str(value).strip().lower()
            if text not in ("true", "false"):
                raise ConfigError(f"{where}: expected true or false, got {value!r}")
            value = text == "true"
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {type(value).__name__} {value!r}")
        return value
    if key.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, got {type(value).__name__} {value!r}")
        if key.choices and value not in key.choices:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(key.choices)}")
        if key.reader is not None:  # a file key: an absolute path (relative: to the current folder), or ""
            value = os.path.abspath(os.path.expanduser(value.strip())) if value.strip() else ""
        return value
    if key.kind is int:
        if from_text:
            try:
                value = int(str(value).strip().replace("_", ""))
            except ValueError:
                raise ConfigError(f"{where}: expected an integer, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {type(value).__name__} {value!r}")
        cap = _INT_MAX.get(where, 2**63 - 1 if where.endswith("seed") else 10**9)
        if abs(value) > cap:
            raise ConfigError(f"{where}: must be at most {cap:.3g}, got {value:.3g}")
    else:
        if from_text:
            try:
                value = _eval_number(str(value))
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{where}: must be finite, got an integer too large for a float") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        if value != 0 and abs(value) < 1e-300:
            raise ConfigError(f"{where}: {value!r} is too small to compute with (use 0 or |value| >= 1e-300)")
    if key.check is not None:
        msg = key.check(value)
        if msg:
            raise ConfigError(f"{where}: {msg}, got {value!r}")
    return value


# --- the Config object -------------------------------------------------------


class _Section:
    """Read-only attribute view of one section (``cfg.vehicle.mb``)."""

    __slots__ = ("_name", "_values")

    def __init__(self, name: str, values: Mapping[str, Any]):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", values)

    def __getattr__(self, item: str) -> Any:
        try:
            return self._values[item]
        except KeyError:
            raise AttributeError(f"{self._name}.{item}: unknown key") from None

    def __setattr__(self, item: str, value: Any) -> None:
        raise AttributeError("Config is frozen: use Config.replace()")

    def __repr__(self) -> str:
        return f"<[{self._name}] {dict(self._values)}>"


class Config:
    """A validated, immutable configuration.

    Read values as ``cfg.vehicle.mb`` or ``cfg["vehicle.mb"]``; derive a new
    configuration with :meth:`replace`.  Every value is in SI units.
    """

    __slots__ = ("_values", "_sections", "_files")

    def __init__(self, values: Mapping[str, Any] | None = None, *, _base: "Config | None" = None):
        merged = dict(_base._values) if _base is not None else dict(_DEFAULTS)
        files = dict(_base._files) if _base is not None else {}  # file keys: dotted -> (content, sha256)
        touched = set()
        for dotted, v in (values or {}).items():
            key = _BY_DOTTED.get(dotted)
            if key is None:
                raise ConfigError(f"{dotted}: unknown key")
            merged[dotted] = _coerce(key, v, from_text=False)
            touched.add(key.section)
            if key.reader is not None:  # read once, here: the Config keeps what it was validated with
                files.pop(dotted, None)
                if merged[dotted]:
                    files[dotted] = _read_file(key, merged[dotted])
        _check_consistency(merged)
        object.__setattr__(self, "_values", MappingProxyType(merged))
        object.__setattr__(self, "_files", MappingProxyType(files))
        # a replace() rebuilds only the sections it changed (continuation rebuilds a car per parameter value)
        secs = {s: _base._sections[s] if _base is not None and s not in touched else
                _Section(s, MappingProxyType({name: merged[dotted] for name, dotted in _SECTION_KEYS[s]}))
                for s in SECTIONS}
        object.__setattr__(self, "_sections", secs)

    def __getattr__(self, item: str) -> _Section:
        try:
            return self._sections[item]
        except KeyError:
            raise AttributeError(f"[{item}]: unknown section") from None

    def __setattr__(self, item: str, value: Any) -> None:
        raise AttributeError("Config is frozen: use Config.replace()")

    def __getitem__(self, dotted: str) -> Any:
        try:
            return self._values[dotted]
        except KeyError:
            raise ConfigError(f"{dotted}: unknown key") from None

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Config) and dict(self._values) == dict(other._values)
                and self.file_digests() == other.file_digests())

    def __hash__(self) -> int:
        return hash(self.digest())

    def __repr__(self) -> str:
        changed = {k: v for k, v in self._values.items() if v != _BY_DOTTED[k].default}
        return f"Config({changed})"

    def as_dict(self) -> dict[str, Any]:
        """Flat ``{"section.key": value}`` copy."""
        return dict(self._values)

    def replace(self, updates: Mapping[str, Any] | None = None, /, **kwargs: Any) -> "Config":
        """Return a copy with some keys changed: ``cfg.replace({"road.frequency": 3.0})``.

        Keyword form uses ``section__key``: ``cfg.replace(road__frequency=3.0)``.
        """
        new = dict(updates or {})
        new.update({k.replace("__", ".", 1): v for k, v in kwargs.items()})
        return Config(new, _base=self)  # only the changed keys are validated again

    def to_toml(self) -> str:
        """The configuration as TOML text, every key with its unit and meaning as a comment."""
        return _dump(self._values)

    def file_content(self, dotted: str) -> Any:
        """The parsed content of a file key (``stops.curve_file``: the (n, 2) table), read and checked when the
        key was set; None when the key is empty."""
        if _BY_DOTTED.get(dotted) is None or _BY_DOTTED[dotted].reader is None:
            raise ConfigError(f"{dotted}: not a file key")
        entry = self._files.get(dotted)
        return None if entry is None else entry[0]

    def file_digests(self) -> dict[str, str]:
        """``{dotted: SHA-256 of the parsed content}`` of the file keys that are set."""
        return {k: v[1] for k, v in self._files.items()}

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the values (the configuration hash).

        A file key (:attr:`Key.reader`) adds ``"<key>#sha256"``: the SHA-256 of the file's parsed content as it
        was read when the key was set, so two different files at the same path never share a cache entry
        keyed by this hash (the report's stage cache, checkpoints, OGY designs).  Without file keys set the
        hash is that of the values alone.
        """
        values = dict(self._values)
        values.update({f"{k}#sha256": sha for k, sha in self.file_digests().items()})
        blob = json.dumps(values, sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()


def _check_consistency(v: Mapping[str, Any]) -> None:
    """Checks that involve several keys."""
    if v["road.n_max"] <= v["road.n_min"]:
        raise ConfigError(f"road.n_max: must exceed road.n_min = {v['road.n_min']!r}, got {v['road.n_max']!r}")
    if v["road.kind"] == "table" and not v["road.table_file"]:
        raise ConfigError("road.table_file: required when road.kind = 'table'")
    param = _BY_DOTTED.get(v["sweep.param"])
    if param is None or param.kind not in (int, float) or param.section == "sweep":
        raise ConfigError(f"sweep.param: {v['sweep.param']!r} is not a numeric configuration key")
    if not v["sweep.fmax"] > v["sweep.fmin"]:
        raise ConfigError(f"sweep.fmax: must exceed sweep.fmin = {v['sweep.fmin']!r}, got {v['sweep.fmax']!r}")


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _dump(values: Mapping[str, Any]) -> str:
    lines = ["# ridechaos configuration: SI units throughout.", ""]
    for section in SECTIONS:
        lines.append(f"[{section}]")
        for key in (k for k in SCHEMA if k.section == section):
            unit = f" [{key.unit}]" if key.unit else ""
            lines.append(f"{key.name} = {_format_value(values[key.dotted])}  # {key.doc}{unit}")
        lines.append("")
    return "\n".join(lines)


# --- loading -----------------------------------------------------------------


def parse_set(assignments: Iterable[str]) -> dict[str, Any]:
    """Parse ``--set section.key=value`` strings into typed values.

    Numbers may be arithmetic expressions of ``pi`` (``road.phase=pi/9``).
    """
    out: dict[str, Any] = {}
    for item in assignments:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        dotted, text = item.split("=", 1)
        dotted = dotted.strip()
        key = _BY_DOTTED.get(dotted)
        if not dotted:
            raise ConfigError(f"--set {item!r}: expected section.key=value (the key is empty)")
        if key is None:
            raise ConfigError(f"--set {dotted}: unknown key")
        out[dotted] = _coerce(key, text.strip(), from_text=True)
    return out


def _flatten_toml(doc: Mapping[str, Any], source: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for section, table in doc.items():
        if section not in SECTIONS:
            raise ConfigError(f"{section}: unknown section in {source}")
        if not isinstance(table, dict):
            raise ConfigError(f"{section}: expected a [{section}] table in {source}")
        for name, value in table.items():
            flat[f"{section}.{name}"] = value
    return flat


def default_config() -> Config:
    """The default configuration (Table 1 vehicle, 2.5 Hz sine road, RK4)."""
    return Config()


def load_config(path: str | Path | None = None, sets: Iterable[str] = (),
                defaults: Mapping[str, Any] | None = None) -> Config:
    """Load a TOML file (or the defaults) and apply ``--set`` overrides.

    A file key's relative path (``stops.curve_file``) is taken relative to the TOML file's folder when it
    comes from the file, and relative to the current directory when it comes from ``sets`` (or from
    :class:`Config` / :meth:`Config.replace` in Python); either way the configuration holds the absolute path.

    Parameters
    ----------
    path : path or None
        TOML file; None for the defaults.
    sets : iterable of str
        ``section.key=value`` overrides applied after the file.
    defaults : mapping, optional
        Values (dotted keys) that replace the schema's defaults where neither the file nor ``sets`` give the
        key: a command's own defaults (``ridechaos control`` runs at the chaotic 4.2 Hz).

    Raises
    ------
    ConfigError
        One line naming the key: unknown key, wrong type, out of range, unreadable file.
    """
    flat: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"--config {str(p)!r}: cannot read ({type(exc).__name__})") from None
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--config {str(p)!r}: invalid TOML ({exc})".replace("\n", " ")) from None
        flat.update(_flatten_toml(doc, str(p)))
        for dotted, v in flat.items():  # a file key's relative path is relative to the TOML file's folder
            key = _BY_DOTTED.get(dotted)
            if key is not None and key.reader is not None and isinstance(v, str) and v.strip():
                flat[dotted] = os.path.join(os.path.dirname(os.path.abspath(p)), os.path.expanduser(v.strip()))
    flat.update(parse_set(sets))
    return Config({**(defaults or {}), **flat})

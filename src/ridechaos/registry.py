"""Plug-in declarations, read from their files without importing them.

A controller is one file in ``ridechaos/control/`` with a module-level ``CONTROLLER = {...}`` literal (its
name, states, configuration keys, hooks); a road kind is one file in ``ridechaos/roads/`` with ``ROAD = {...}``
(its names, whether it is periodic, its keys and outputs; docs/howto/extend.md).  The declarations are Python literals, read here with :func:`ast.literal_eval`, so the
configuration schema, the CLI's choices and help and the report's lists come from them while the compiler is
not yet loaded (``ridechaos --help`` and ``ridechaos config`` stay fast and never import numba).  The
compiled part is imported only when it runs (:func:`ridechaos.control.plugin.get`).
"""

from __future__ import annotations

import ast
import functools
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError

__all__ = ["ControllerDecl", "RoadDecl", "controllers", "controller", "roads", "road"]

_ROOT = Path(__file__).resolve().parent

#: Checks a declared key may name (``config.Key.check``); ``"at_least N"`` for integers.
KEY_CHECKS = ("positive", "nonnegative", "unit_interval", "tolerance")
#: Hooks a controller may declare (functions of its module; docs/howto/extend.md).
CONTROLLER_HOOKS = ("switch_on", "per_period", "design", "lane_law", "lane_system", "register_law")
#: Report studies a controller may join.
REPORT_LISTS = ("comparison", "robustness", "stops")
#: The optional metrics a controller may declare: ``gain_bound_eq13``, the paper's switching-gain bound (13) along
#: its run (:func:`ridechaos.metrics.gain_bound`), defined for the sliding laws only.
CONTROLLER_METRICS = ("gain_bound_eq13",)


@dataclass(frozen=True)
class ControllerDecl:
    """What a controller file declares (``CONTROLLER = {...}``).

    Attributes
    ----------
    name : str
        The ``--controller`` / ``control.kind`` value.
    module : str
        Its module, ``ridechaos.control.<file>``.
    doc : str
        One line for the help.
    order : int
        Position in lists (CLI help, warmup, report).
    states : tuple of (str, str)
        The controller's own states (name, SI unit), integrated after the car's 8.
    keys : tuple of tuple
        ``[control]`` keys ``(name, kind, default, unit, doc[, check[, choices]])``, ``kind`` one of
        ``"float"``, ``"int"``, ``"str"``.
    hooks : tuple of str
        Of :data:`CONTROLLER_HOOKS`: ``switch_on(cp, y, y_delayed)`` at t_on, ``per_period(cp, design, x)``
        between periods (the run loop then holds its input over each period), ``design(config)``,
        ``lane_law(l, y, F, Q, sth, cth)``: the law in SIMD lanes for controlled ensembles
        (:mod:`ridechaos.control.lane_loop`), ``lane_system(system) -> LaneSpec``: a lane form of its own
        (states, auxiliary history: :mod:`ridechaos.control.sliding_lanes`), ``register_law(system, y, yd, sd, cd, sth, cth, variant)``:
        the law on values for one run in registers (:mod:`ridechaos.control.register_loop`; ``variant`` from the
        module's optional ``register_variant(cp)``).
    keeps_force_history : bool
        Its delay history also keeps the closed-loop outputs (a law that reads its own past switching term).
    fullcar : bool
        Runs on each side of the full car (its law reads only its side's loop).
    report : tuple of str
        Of :data:`REPORT_LISTS`: the report's studies that include it.
    metrics : tuple of str
        Of :data:`CONTROLLER_METRICS`: the optional metrics its runs get.
    compile_s : float
        Typical first-compile time [s] of its loop on a 2-core machine (the CLI's compile notice).
    road_free : bool
        Its ``parameters(config, model)`` read no ``[road]`` key and nothing of the model's road, so that a
        controlled ensemble over the sine road's keys (the usual controlled map) designs it once and packs the
        members by array arithmetic (:func:`ridechaos.control.ensemble.controlled_ensemble`).
    """

    name: str
    module: str
    doc: str
    order: int
    states: tuple[tuple[str, str], ...]
    keys: tuple[tuple, ...]
    hooks: tuple[str, ...]
    keeps_force_history: bool
    fullcar: bool
    report: tuple[str, ...]
    metrics: tuple[str, ...]
    compile_s: float
    road_free: bool = False

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s[0] for s in self.states)

    @property
    def state_units(self) -> tuple[str, ...]:
        return tuple(s[1] for s in self.states)


@dataclass(frozen=True)
class RoadDecl:
    """What a road file declares (``ROAD = {...}``), per ``road.kind`` name.

    Attributes
    ----------
    name, module, doc, order
        As for a controller; a file may declare several names (``"name": [...]``) that its ``make`` tells apart.
    periodic : bool
        The kind is periodic (its ``make`` gives the period): the stroboscopic analyses, sweeps, maps and
        delayed controllers with tau = T need it.
    keys : tuple of tuple
        Its own ``[road]`` keys, the form of a controller's.
    outputs : tuple of (str, str)
        Extra outputs ``Road.outputs(t)`` gives (name, SI unit), written by ``simulate``.
    """

    name: str
    module: str
    doc: str
    order: int
    periodic: bool
    keys: tuple[tuple, ...]
    outputs: tuple[tuple[str, str], ...]


def _literal(path: Path, var: str):
    """The literal assigned to ``var`` at module level in ``path``, or None."""
    text = path.read_text(encoding="utf-8")
    if f"\n{var} = " not in text and not text.startswith(f"{var} = "):
        return None
    for node in ast.parse(text, filename=str(path)).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == var for t in node.targets):
            try:
                return ast.literal_eval(node.value)
            except ValueError as e:
                raise ValueError(f"{path.name}: {var} must be a Python literal ({e})") from None
    return None


def _declarations(folder: str, var: str, fields: set[str]):
    """(path, where, literal) of every file of ``folder`` that declares ``var``; unknown fields are refused."""
    for path in sorted((_ROOT / folder).glob("*.py")):
        d = _literal(path, var)
        if d is None:
            continue
        where = f"{folder}/{path.name}"
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"{where}: {var} has unknown fields {sorted(unknown)}")
        yield path, where, d


def _by_name(found: list, what: str) -> dict:
    """The declarations by name in declared order; a name declared twice is an error."""
    found.sort(key=lambda c: (c.order, c.name))
    names = [c.name for c in found]
    if len(set(names)) != len(names):
        raise ValueError(f"{what}: a name is declared twice: {names}")
    return {c.name: c for c in found}


def _find(table: dict, name: str, where: str):
    try:
        return table[name]
    except KeyError:
        raise ConfigError(f"{where}: {name!r} is not one of {', '.join(table)}") from None


def _check_keys(where: str, keys) -> tuple[tuple, ...]:
    out = []
    for k in keys:
        if not isinstance(k, tuple) or not 5 <= len(k) <= 7:
            raise ValueError(f"{where}: a key is (name, kind, default, unit, doc[, check[, choices]]), got {k!r}")
        if k[1] not in ("float", "int", "str", "bool"):
            raise ValueError(f"{where}: key {k[0]!r}: kind {k[1]!r} is not float, int, str or bool")
        check = k[5] if len(k) > 5 else None
        if check is not None and check not in KEY_CHECKS and not str(check).startswith("at_least "):
            raise ValueError(f"{where}: key {k[0]!r}: check {check!r} is not one of {KEY_CHECKS} or 'at_least N'")
        out.append(tuple(k))
    return tuple(out)


@functools.lru_cache(maxsize=1)
def controllers() -> dict[str, ControllerDecl]:
    """Every declared controller by name, in declared order."""
    found = []
    fields = {"name", "doc", "order", "states", "keys", "hooks", "keeps_force_history", "fullcar", "report",
              "metrics", "compile_s", "road_free"}
    for path, where, d in _declarations("control", "CONTROLLER", fields):
        hooks = tuple(d.get("hooks", ()))
        if set(hooks) - set(CONTROLLER_HOOKS):
            raise ValueError(f"{where}: hooks must be of {CONTROLLER_HOOKS}, got {hooks}")
        if "per_period" in hooks and "design" not in hooks:
            raise ValueError(f"{where}: a per_period hook needs the design hook that builds its input")
        if "per_period" in hooks and d.get("fullcar", False):
            raise ValueError(f"{where}: the full-car loop has no per-period hook; declare fullcar false")
        if "lane_law" in hooks and (d.get("states") or d.get("keeps_force_history") or "switch_on" in hooks):
            raise ValueError(f"{where}: a lane law has no states, force history or switch-on hook")
        # a per-period input is allowed: the drivers (one run, the scalar and the lane ensembles) call the kernel
        # once per period and the law reads the held input from cp (OGY)
        if "register_law" in hooks and (d.get("states") or d.get("keeps_force_history") or "switch_on" in hooks):
            raise ValueError(f"{where}: a register law has no states, force history or switch-on hook")
        report = tuple(d.get("report", ()))
        if set(report) - set(REPORT_LISTS):
            raise ValueError(f"{where}: report must be of {REPORT_LISTS}, got {report}")
        metrics = tuple(d.get("metrics", ()))
        if set(metrics) - set(CONTROLLER_METRICS):
            raise ValueError(f"{where}: metrics must be of {CONTROLLER_METRICS}, got {metrics}")
        found.append(ControllerDecl(
            name=d["name"], module=f"ridechaos.control.{path.stem}", doc=d.get("doc", ""), order=int(d["order"]),
            states=tuple(tuple(s) for s in d.get("states", ())), keys=_check_keys(where, d.get("keys", ())),
            hooks=hooks, keeps_force_history=bool(d.get("keeps_force_history", False)),
            fullcar=bool(d.get("fullcar", False)), report=report, metrics=metrics,
            compile_s=float(d.get("compile_s", 10.0)), road_free=bool(d.get("road_free", False))))
    return _by_name(found, "controllers")


def controller(name: str, where: str = "--controller") -> ControllerDecl:
    """The declaration of ``name``; an unknown name is a :class:`ConfigError` naming the known ones."""
    return _find(controllers(), name, where)


@functools.lru_cache(maxsize=1)
def roads() -> dict[str, RoadDecl]:
    """Every declared road kind by name, in declared order."""
    found = []
    for path, where, d in _declarations("roads", "ROAD", {"name", "doc", "order", "periodic", "keys", "outputs"}):
        keys = _check_keys(where, d.get("keys", ()))
        for i, name in enumerate([d["name"]] if isinstance(d["name"], str) else d["name"]):
            found.append(RoadDecl(name=name, module=f"ridechaos.roads.{path.stem}", doc=d.get("doc", ""),
                                  order=int(d["order"]) + i, periodic=bool(d.get("periodic", False)),
                                  keys=keys if i == 0 else (), outputs=tuple(tuple(o) for o in d.get("outputs", ()))))
    return _by_name(found, "roads")


def road(name: str, where: str = "road.kind") -> RoadDecl:
    """The declaration of road kind ``name``; an unknown kind is a :class:`ConfigError`."""
    return _find(roads(), name, where)

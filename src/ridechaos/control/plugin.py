"""The controllers at run time: a declaration (:mod:`ridechaos.registry`) joined to its compiled module.

:func:`get` imports a controller's file on first use and builds its closed loop from its ``law``
(:func:`ridechaos.control.common.closed_loop_system`); what the loop needs beyond the law (its parameters,
hooks, states) comes from the declaration, never from probing the module.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass

import numpy as np

from .. import registry
from ..registry import ControllerDecl

__all__ = ["Controller", "get", "names"]


def _no_switch_on(cp: np.ndarray, y: np.ndarray, y_delayed: np.ndarray) -> None:
    """A controller without a switch-on hook: nothing to record at t_on."""


@dataclass(frozen=True)
class Controller:
    """A registered controller, ready to run.

    ``system`` is its closed-loop system spec (tag, right-hand side and outputs from its law), ``law`` the
    compiled law itself (the full car calls it once per side), ``parameters(config, model) -> cp``, and
    the hooks of the declaration (``switch_on`` always callable; ``per_period`` and ``design`` None when
    not declared).
    """

    decl: ControllerDecl
    module: object
    system: object
    law: object
    parameters: object
    switch_on: object
    per_period: object
    design: object
    #: its closed loop's lane form (:mod:`ridechaos.control.lane_loop`), or None
    lanes: object = None

    @property
    def name(self) -> str:
        return self.decl.name

    @property
    def n_states(self) -> int:
        return len(self.decl.states)


def names(report: str | None = None, *, fullcar: bool | None = None) -> tuple[str, ...]:
    """Controller names in declared order; ``report``: only those of that report list; ``fullcar``: only those
    that do (True) or do not (False) run on the full car."""
    return tuple(n for n, d in registry.controllers().items()
                 if (report is None or report in d.report) and (fullcar is None or d.fullcar == fullcar))


def get(name: str, where: str = "--controller") -> Controller:
    """The controller ``name``, its file imported and its loop registered once per process; an unknown name
    is a :class:`~ridechaos.errors.ConfigError` naming ``where`` and the known ones."""
    registry.controller(name, where)
    return _load(name)


@functools.lru_cache(maxsize=None)
def _load(name: str) -> Controller:
    from .common import closed_loop_system

    decl = registry.controller(name)
    mod = importlib.import_module(decl.module)
    for fn in ("law", "parameters", *decl.hooks):
        if not callable(getattr(mod, fn, None)):
            raise TypeError(f"{decl.module}: declares controller {name!r} but defines no {fn}()")
    system = closed_loop_system(mod.__name__.rsplit(".", 1)[1], mod.law, len(decl.states))
    hooks = {h: getattr(mod, h) if h in decl.hooks else None
             for h in ("switch_on", "per_period", "design", "lane_law", "lane_system", "register_law")}
    lanes = None
    if hooks["lane_system"] is not None:  # a lane form of its own (states, auxiliary history: sliding_lanes)
        lanes = hooks["lane_system"](system)
    elif hooks["lane_law"] is not None:
        from .lane_loop import closed_loop_lanes

        lanes = closed_loop_lanes(system, hooks["lane_law"], getattr(mod, "LANE_READS_DELAY", True),
                                  getattr(mod, "lane_delayed_pitch", None))
    if hooks["register_law"] is not None:
        from .register_loop import closed_loop_registers

        closed_loop_registers(system, hooks["register_law"], getattr(mod, "register_variant", None),
                              getattr(mod, "LANE_READS_DELAY", True))
    return Controller(decl, mod, system, mod.law, mod.parameters, hooks["switch_on"] or _no_switch_on,
                      hooks["per_period"], hooks["design"], lanes)

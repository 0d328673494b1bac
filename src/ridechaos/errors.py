"""The package's error for bad input (the bottom layer: every other module may raise it)."""

from __future__ import annotations

__all__ = ["ConfigError", "DesignError"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    The message is a single line that starts with the dotted key (or the option) at fault; the CLI prints it
    and exits with code 2.
    """


class DesignError(ConfigError):
    """A controller cannot be designed on this configuration (e.g. no period-1 target orbit was found).

    A :class:`ConfigError` for a single run (exit 2 at the CLI); an ensemble may instead flag the member
    (:data:`ridechaos.integrate.rk.STATUS_NO_DESIGN`) and run the others: a map's point without a design.
    """

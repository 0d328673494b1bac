"""The package's error for bad input (the bottom layer: every other module may raise it)."""

from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    The message is a single line that starts with the dotted key (or the option) at fault; the CLI prints it
    and exits with code 2.
    """

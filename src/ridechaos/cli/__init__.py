"""The ``ridechaos`` command: parse, call one API function, print or write.

Exit codes: 0 success, 1 the run failed (diverged, non-finite), 2 bad input.  Heavy modules (the compiled
core, xarray, matplotlib) are imported inside the commands so that ``ridechaos --help`` stays fast.

:mod:`.app` holds the Typer application, :mod:`.commands` the study commands of the passive car,
:mod:`.control` the control commands, :mod:`.tools` the provenance, cache and warm-up commands, :mod:`.shell`
what they share (configuration, output checks, saving, progress, the compile notice) and :mod:`.entry` the
entry point :func:`main`.
"""

from .app import app
from .entry import main
from .shell import EXIT_BAD_INPUT, EXIT_FAILED

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "app", "main"]

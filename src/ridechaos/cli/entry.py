"""The entry point of ``ridechaos``: runs the command line and maps every outcome to an exit code (0 success,
1 the run failed or an output could not be written, 2 bad input, 130 interrupted), each failure in one line
on stderr, never a traceback (``RIDECHAOS_DEBUG=1`` shows it)."""

from __future__ import annotations

import os
import sys

import typer

from .. import _checkpoint
from ..config import ConfigError
from ..outputs import OutputFailed, failures, reset_failures
from . import commands, control, tools  # noqa: F401  (they register their commands on app)
from .app import app
from .shell import EXIT_BAD_INPUT, EXIT_FAILED, CompileNotice, state


def main(argv: list[str] | None = None) -> int:
    """Entry point: every bad input ends in one line on stderr and exit code 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    state["argv"] = list(argv)
    if "-q" in argv or "--quiet" in argv:  # accepted anywhere on the line, not only before the command
        argv = [a for a in argv if a not in ("-q", "--quiet")]
        state["quiet"] = True
        argv.insert(0, "--quiet")
    reset_failures()
    try:
        # a finished run's checkpoint is removed only once its outputs are written (kept if a write fails)
        with _checkpoint.removal_deferred() as finished, CompileNotice(argv):
            try:
                rv = app(args=argv, prog_name="ridechaos", standalone_mode=False)
            except typer.Exit as exc:
                if exc.exit_code in (0, EXIT_FAILED) and not failures():
                    _checkpoint.drop(finished)
                raise
            if not failures() and rv in (None, 0, EXIT_FAILED):
                _checkpoint.drop(finished)
    except ConfigError as exc:
        typer.echo(f"error: {exc}", err=True)
        return EXIT_BAD_INPUT
    except typer.Exit as exc:
        if exc.exit_code == 130:  # typer's own handling of Ctrl-C
            typer.echo("error: interrupted", err=True)
        return EXIT_FAILED if failures() and exc.exit_code == 0 else exc.exit_code
    except OutputFailed as exc:  # a write during the run failed; what was written is kept and said
        typer.echo(f"error: {exc}".replace("\n", " "), err=True)
        return EXIT_FAILED
    except OSError as exc:  # the storage failed somewhere not foreseen: one line, not a traceback
        if os.environ.get("RIDECHAOS_DEBUG"):
            raise
        from ..outputs import describe

        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        typer.echo(f"error: a file operation failed{where}: {describe(exc)}", err=True)
        return EXIT_FAILED
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("error: interrupted", err=True)
        return 130
    except (MemoryError, ArithmeticError, __import__("numpy").linalg.LinAlgError) as exc:
        if os.environ.get("RIDECHAOS_DEBUG"):
            raise
        typer.echo(f"error: the computation failed: {type(exc).__name__}: {exc}".replace("\n", " "), err=True)
        return EXIT_FAILED
    except typer.TyperException as exc:  # usage errors: unknown option, bad value, missing argument
        msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        ctx = getattr(exc, "ctx", None)
        name = getattr(getattr(ctx, "command", None), "name", None)
        hint = f" (see `ridechaos {name} --help`)" if name and name != "ridechaos" else ""
        typer.echo(f"error: {msg}{hint}".replace("\n", " "), err=True)
        return EXIT_BAD_INPUT
    if rv == 130:  # typer returns Ctrl-C's exit code when not standalone
        typer.echo("error: interrupted", err=True)
    rv = rv if isinstance(rv, int) else 0
    if failures() and rv in (0, EXIT_FAILED):  # an output could not be written: said, and kept elsewhere
        return EXIT_FAILED
    return rv

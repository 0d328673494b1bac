"""The Typer application of ``ridechaos`` and its global options (--version, --quiet)."""

from __future__ import annotations

import typer

from .._version import __version__
from .shell import state

app = typer.Typer(
    name="ridechaos",
    help="Nonlinear vehicle ride dynamics: half-car simulation, jumps, chaos, and delayed-feedback chaos control.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"ridechaos {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print only errors and --json output."),
) -> None:
    state["quiet"] = quiet

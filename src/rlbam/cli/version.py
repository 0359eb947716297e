"""``rlbam --version``: the app's callback, whose one option prints the version and exits."""

from __future__ import annotations

import typer

from rlbam import __version__


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"rlbam {__version__}")
        raise typer.Exit()


def version_option(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                 help="Print rlbam's version and exit."),
) -> None:
    """rlbam: teach a social robot where to look (RLBAM: reinforcement learning with habituation)."""


__all__ = ["version_option"]

"""What every command shares: the app, the console, errors that name the option, shared options."""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.errors import MarkupError
from rich.markup import escape

app = typer.Typer(
    help="rlbam: teach a social robot where to look (RLBAM: reinforcement learning with habituation).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


class SafeConsole(Console):
    """A console on which a user's text cannot crash a command: messages quote paths and file
    contents, and one that reads as broken markup (``[/b]``) is printed as plain text instead."""

    def print(self, *objects, **options) -> None:  # type: ignore[override]
        try:
            super().print(*objects, **options)
        except MarkupError:
            super().print(*objects, **{**options, "markup": False})


console = SafeConsole()


def _fail(message: str) -> NoReturn:
    # the message may quote a user's file ("[/b]" ...): escaped, never read as markup
    console.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)  # one line, never wrapped
    raise typer.Exit(code=2)


def out_error(option: str, path: object, exc: OSError) -> str:
    """One line naming the output option that failed and why (docs/design.md#output-errors)."""
    reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    where = getattr(exc, "filename", None)
    if where is not None and str(where) != str(path):
        reason = f"{reason}: {where}"
    return f"{option}: cannot write {path} ({reason})"


_NOISE_OPTIONS = {
    "miss_rate": "--miss-rate",
    "distance_sigma_m": "--distance-sigma",
    "activity_confusion": "--activity-confusion",
    "orientation_sigma_deg": "--orientation-sigma",
}
_SIMULATE_OPTIONS = {"scenario": "--scenario", "seconds": "--seconds", "seed": "--seed", "n_persons": "--persons"}

# Options that `simulate` and `run` share: declared once, so both explain them alike.
_SEED_OPTION = typer.Option(0, help="Seed of the scenario and of the perception noise: the same seed gives the same stream.")
_PERSONS_OPTION = typer.Option(None, "--persons", help="multiparty: how many persons, 1..6 (default: random 2..6); crowd: 7..12 (default: random).")
_MISS_RATE_OPTION = typer.Option(0.0, "--miss-rate", help="Perception noise: probability that a present person is not detected in a frame, 0..1.")
_DISTANCE_SIGMA_OPTION = typer.Option(0.0, "--distance-sigma", help="Perception noise: SD (metres) of Gaussian noise on a person's distance (bearing kept).")
_ACTIVITY_CONFUSION_OPTION = typer.Option(0.0, "--activity-confusion", help="Perception noise: probability that a person's social cue is read as another one, 0..1.")
_ORIENTATION_SIGMA_OPTION = typer.Option(0.0, "--orientation-sigma", help="Perception noise: SD (degrees) of Gaussian noise on a person's orientation theta.")


def _option_message(message: str, options: dict[str, str]) -> str:
    """``field: reason`` -> ``--option (field): reason`` for the option that sets the field."""
    field, sep, rest = message.partition(":")
    return f"{options[field]} ({field}):{rest}" if sep and field in options else message


def _perception_noise(miss_rate: float, distance_sigma: float, activity_confusion: float, orientation_sigma: float):
    """The perception-noise model of the noise options; ValueError names the option."""
    from rlbam.perception import PerceptionNoise

    try:
        return PerceptionNoise(
            miss_rate=miss_rate,
            distance_sigma_m=distance_sigma,
            activity_confusion=activity_confusion,
            orientation_sigma_deg=orientation_sigma,
        )
    except ValueError as exc:
        raise ValueError(_option_message(str(exc), _NOISE_OPTIONS)) from None



def _with_default(option, default, note: str):
    """A shared option declaration with another default and a note added to its help."""
    import copy

    changed = copy.copy(option)
    changed.default = default
    changed.help = f"{option.help} {note}"
    return changed


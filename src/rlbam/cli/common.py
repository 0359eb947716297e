"""What every command shares: the app, the console, errors that name the option, shared options."""

from __future__ import annotations

from typing import Any, NoReturn

import typer
from rich import box
from rich.console import Console
from rich.errors import MarkupError
from rich.markup import escape
from rich.table import Table
from typer.core import TyperGroup

from rlbam.files.extras import MissingExtraError

class _Commands(TyperGroup):
    """The app's group: a command that needs an extra that is not installed (torch, onnx, ray)
    ends on one line naming the ``pip install`` instead of a traceback."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except MissingExtraError as exc:
            exit_error(str(exc))


app = typer.Typer(
    help="rlbam: teach a social robot where to look (RLBAM: reinforcement learning with habituation).",
    cls=_Commands,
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


def plain_output(stream=None) -> bool:
    """True when the output is not a terminal (a log, a pipe, CI): plain text then."""
    import sys

    stream = stream if stream is not None else sys.stdout
    try:
        return not stream.isatty()
    except (AttributeError, ValueError):
        return True


def make_console(stderr: bool = False) -> Console:
    """A terminal gets rich's tables and colours; anything else plain text: ASCII tables
    (Markdown pipes), no colour, no wrapping of long lines (a log reader's viewer wraps them,
    and never mid-word). Either way a :class:`SafeConsole`."""
    import sys

    if plain_output(sys.stderr if stderr else sys.stdout):
        return SafeConsole(stderr=stderr, width=1000, soft_wrap=True, no_color=True, highlight=False, emoji=False)
    return SafeConsole(stderr=stderr)


def new_table(*args, **kwargs) -> Table:
    """A rich table; in plain output its frame is ASCII (Markdown's pipes) instead of box drawing."""
    if plain_output():
        kwargs.setdefault("box", box.MARKDOWN)
    return Table(*args, **kwargs)


def bar_column(**kwargs):
    """A progress bar column; in plain output a percentage instead (no box-drawing bar in a log)."""
    from rich.progress import BarColumn, TextColumn

    return TextColumn("{task.percentage:>3.0f}%") if plain_output() else BarColumn(**kwargs)


console = make_console()


def exit_error(message: str) -> NoReturn:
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
SIMULATE_OPTIONS = {"scenario": "--scenario", "seconds": "--seconds", "seed": "--seed", "n_persons": "--persons"}

# Options that `simulate` and `run` share: declared once, so both explain them alike.
SEED_OPTION = typer.Option(0, help="Seed of the scenario and of the perception noise: the same seed gives the same stream.")
PERSONS_OPTION = typer.Option(None, "--persons", help="multiparty: how many persons, 1..6 (default: random 2..6); crowd: 7..12 (default: random).")
MISS_RATE_OPTION = typer.Option(0.0, "--miss-rate", help="Perception noise: probability that a present person is not detected in a frame, 0..1.")
DISTANCE_SIGMA_OPTION = typer.Option(0.0, "--distance-sigma", help="Perception noise: SD (metres) of Gaussian noise on a person's distance (bearing kept).")
ACTIVITY_CONFUSION_OPTION = typer.Option(0.0, "--activity-confusion", help="Perception noise: probability that a person's social cue is read as another one, 0..1.")
ORIENTATION_SIGMA_OPTION = typer.Option(0.0, "--orientation-sigma", help="Perception noise: SD (degrees) of Gaussian noise on a person's orientation theta.")


def option_message(message: str, options: dict[str, str]) -> str:
    """``field: reason`` -> ``--option (field): reason`` for the option that sets the field."""
    field, sep, rest = message.partition(":")
    return f"{options[field]} ({field}):{rest}" if sep and field in options else message


def perception_noise(miss_rate: float, distance_sigma: float, activity_confusion: float, orientation_sigma: float):
    """The perception-noise model of the noise options; ValueError names the option."""
    from rlbam.world.perception import PerceptionNoise

    try:
        return PerceptionNoise(
            miss_rate=miss_rate,
            distance_sigma_m=distance_sigma,
            activity_confusion=activity_confusion,
            orientation_sigma_deg=orientation_sigma,
        )
    except ValueError as exc:
        raise ValueError(option_message(str(exc), _NOISE_OPTIONS)) from None



def with_default(option, default, note: str):
    """A shared option declaration with another default and a note added to its help."""
    import copy

    changed = copy.copy(option)
    changed.default = default
    changed.help = f"{option.help} {note}"
    return changed



# -- own scenes, own profile, file kinds (docs/design.md#own-scenes, #own-saliency-profile) ----
PROFILE_HELP = ("Saliency profile: paper (the paper's tables), low-contact or high-contact (culture-specific "
                 "gaze norms: docs/design.md#culture-specific-profiles; rlbam profiles --list) or a TOML file of "
                 "your own (every table of the EA model; see examples/profile.toml).")
_SCENES_HELP = ("Training scenes: mix (half the 51 test states, half simulator frames), test, sim, or a "
                "FILE.jsonl of your own scenes (scene JSON per line; its train part is trained on, its held-out "
                "test part scored; see --test-fraction, --split-seed).")
TEST_FRACTION_OPTION = typer.Option(0.2, "--test-fraction", help="--scenes FILE.jsonl: share of its groups held out for testing (a line's `group`, else consecutive frames at most 1 s apart; seeded by --split-seed; docs/design.md#own-scenes).")
SPLIT_SEED_OPTION = typer.Option(0, "--split-seed", help="--scenes FILE.jsonl: seed of the train/test split; the same file and seed give the same split everywhere.")


def profile_option(value: str | None, option: str = "--profile"):
    """--profile as a SaliencyProfile (None when not given); errors name the option and the key."""
    if value is None:
        return None
    from rlbam.world.profile_file import resolve_profile

    try:
        return resolve_profile(value)
    except ValueError as exc:
        exit_error(f"{option}: {exc}")


def scenes_option(value: str, test_fraction: float = 0.2, split_seed: int = 0) -> tuple[str, dict]:
    """--scenes: a named source -> (name, {}); a scene file -> ("file", {"scene_file": its spec})."""
    from pathlib import Path

    from rlbam.envs import SOURCES

    if value in SOURCES and value != "file":
        return value, {}
    from rlbam.world.user_scenes import scene_file_spec

    path = Path(value)
    if not path.is_file():
        named = ", ".join(s for s in SOURCES if s != "file")
        exit_error(f"--scenes: {value!r} is neither a named source ({named}) nor an existing scene file (.jsonl)")
    kind = _kind(path)
    if kind.kind not in ("scenes", "other"):
        exit_error(f"--scenes: {path} is {kind.description}, not a scene file (scene JSON, one per line)")
    try:
        return "file", {"scene_file": scene_file_spec(path, test_fraction, split_seed)}
    except ValueError as exc:
        message = str(exc)
        exit_error(message if message.startswith(str(path)) else f"--scenes: {option_message(message, {'test_fraction': '--test-fraction', 'split_seed': '--split-seed'})}")


def _kind(path):
    from rlbam.learning.file_kinds import detect

    return detect(path)


def require_kind(path, wanted: str, allowed: tuple[str, ...], option: str, fail=None):
    """Fail, naming ``option``, with what to do when ``path`` is not of an ``allowed`` kind."""
    from rlbam.learning.file_kinds import advice

    kind = _kind(path)
    # an unrecognised file (damaged, truncated, foreign) is left to the loader, whose error names
    # the file and the part that is wrong; the advice is for rlbam's other kinds of file
    if kind.kind not in allowed and kind.kind != "other":
        (fail or exit_error)(f"{option}: {advice(path, kind, wanted)}")
    return kind

"""The ``rlbam`` command in the ROS venv, where typer and rich are not installed.

The ROS venv (Debian's Python with ``--system-site-packages``, ``pip install --no-deps -e .``)
has numpy and ROS 1 but not the dev install's libraries, so ``rlbam`` there offers the two
commands that need ROS, with their own argparse help, and says where the others run.
"""

from __future__ import annotations

import sys

COMMANDS = {
    "ros": ("rlbam.runtime.ros.bridge", "the ROS 1 gaze node (ROS4HRI in, /look_at out)"),
    "ros-sim": ("rlbam.runtime.ros.sim", "a simulator scenario published as ROS4HRI perception and TF"),
    "bag2jsonl": ("rlbam.runtime.ros.bag", "a recorded bag -> scene JSON lines and trials (needs rosbags)"),
}


def app(argv: list[str] | None = None) -> int:
    import importlib

    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--version"]:
        from rlbam import __version__

        print(f"rlbam {__version__}")
        return 0
    if not args or args[0] in ("-h", "--help") or args[0] not in COMMANDS:
        lines = ["usage: rlbam {ros,ros-sim,bag2jsonl} ... (this Python has no typer: the ROS install)", ""]
        lines += [f"  {name:<10} {about}" for name, (_, about) in COMMANDS.items()]
        lines += ["", "The other commands (train, run, validate, ...) run from the dev install's rlbam."]
        known = not args or args[0] in ("-h", "--help")
        print("\n".join(lines) if known else f"rlbam: {args[0]!r} is not available here.\n" + "\n".join(lines),
              file=sys.stdout if known else sys.stderr)
        return 0 if known else 2
    module = importlib.import_module(COMMANDS[args[0]][0])
    return module.main(args[1:])


def main() -> None:
    sys.exit(app())

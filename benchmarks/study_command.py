"""Wall and CPU time of the README's first command, ``rlbam study --scale quick``, end to end.

    python benchmarks/study_command.py [--previous OLD/src] [--rounds 3] [--scale quick] [--workers N]

Target (issue 23, item 3): the quick study with its report in at most 10 s on the 2-core machine.
Each round runs the command as a user does, a fresh process into a fresh directory, and times
it from start to exit: the runs, the baselines, the report, and the processes' exits, which
``benchmarks/study_wall.py`` (timing inside one process) cannot see. CPU is user + system of the
command and every process it started and waited for. With ``--previous`` another checkout's
``src`` is timed too, alternating with this one round by round (both see the same load), and the
medians' ratio is printed. The two must give the same numbers: each round's study is compared
with the first (``rlbam compare``).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"
TARGET_S = 10.0


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_once(src: Path, scale: str, workers: int | None, out: Path) -> tuple[float, float]:
    """One ``rlbam study`` from an empty directory: wall seconds and CPU seconds."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    command = [sys.executable, "-m", "rlbam", "study", "--scale", scale, "--out", str(out)]
    if workers:
        command += ["--workers", str(workers)]
    cpu0, wall0 = children_cpu(), time.perf_counter()
    done = subprocess.run(command, env=env, cwd=out.parent, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - wall0, children_cpu() - cpu0
    if done.returncode != 0:
        raise SystemExit(f"{src}: rlbam study failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return wall, cpu


def same_numbers(a: Path, b: Path) -> str:
    done = subprocess.run([sys.executable, "-m", "rlbam", "compare", str(a), str(b)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(HERE)})
    lines = done.stdout.strip().splitlines()
    return lines[-1] if lines else done.stderr.strip()[-300:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--previous", type=Path, default=None, help="another checkout's src/ to time beside this one")
    parser.add_argument("--rounds", type=int, default=3, help="rounds (each runs every version once; default 3)")
    parser.add_argument("--scale", default="quick", help="study scale (default: quick)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: every core)")
    args = parser.parse_args()

    versions = {"this": HERE} | ({"previous": args.previous.resolve()} if args.previous else {})
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in versions}
    print(f"study_command: rlbam study --scale {args.scale}, {args.rounds} rounds, {os.cpu_count()} cores, "
          f"versions: " + ", ".join(f"{name} {src}" for name, src in versions.items()))
    with tempfile.TemporaryDirectory(prefix="rlbam-study-command-") as tmp:
        first: Path | None = None
        for i in range(args.rounds):
            for name, src in (versions.items() if i % 2 == 0 else reversed(versions.items())):
                out = Path(tmp) / f"{name}-{i}"
                load = os.getloadavg()[0]
                wall, cpu = run_once(src, args.scale, args.workers, out)
                times[name].append((wall, cpu))
                check = "" if first is None else f"; vs the first: {same_numbers(first, out)}"
                first = first or out
                print(f"round {i + 1} {name:8s} wall {wall:6.2f} s  CPU {cpu:6.2f} s  (load {load:.2f} before){check}")
    medians = {name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t)) for name, t in times.items()}
    for name, (wall, cpu) in medians.items():
        print(f"median   {name:8s} wall {wall:6.2f} s  CPU {cpu:6.2f} s")
    if "previous" in medians:
        (w1, c1), (w0, c0) = medians["this"], medians["previous"]
        print(f"ratio    previous / this: wall {w0 / w1:.2f}x, CPU {c0 / c1:.2f}x")
    if args.scale == "quick":
        wall = medians["this"][0]
        print(f"target   <= {TARGET_S:.0f} s wall (an idle 2-core machine): {'MET' if wall <= TARGET_S else 'NOT MET'} here")


if __name__ == "__main__":
    main()

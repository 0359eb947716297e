"""Wall time, CPU time and peak memory of the whole paper-scale study, from an empty directory.

    python benchmarks/study_wall.py [--scale paper] [--protocol held-out[,seen]] [--workers N] [--out DIR]

Target (issues 4 and 8): all 54 runs of the default study (3 methods x 2 modes x 9 seeds, protocol
held-out, 10,000 episodes each, 51 x 20 test episodes and 51 x 20 stress episodes) in at most
60 s on a 2-core machine. The paper: about 45 minutes per run,
40.5 hours in all. Baselines, statistics, figures and the report are timed separately.
"""

from __future__ import annotations

import argparse
import platform
import resource
import tempfile
import time
from pathlib import Path

from rlbam.evaluation import baselines
from rlbam.study.grid import build_config
from rlbam.study.report import write_report
from rlbam.study.runner import default_workers, run_study

PAPER_HOURS = 40.5
TARGET_S = 60.0


def cpu_seconds() -> float:
    """User + system CPU of this process and of its finished children (the workers)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", default="paper", help="study scale (default: paper)")
    parser.add_argument("--protocol", default=None, help="comma-separated protocols (default: the scale's, held-out)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: every core)")
    parser.add_argument("--out", type=Path, default=None, help="an empty study directory (default: a fresh temp dir, kept for its report)")
    args = parser.parse_args()

    protocol = tuple(p.strip() for p in args.protocol.split(",")) if args.protocol else None
    config = build_config(args.scale, protocol=protocol)
    workers = args.workers or default_workers()
    out = args.out or Path(tempfile.mkdtemp(prefix="rlbam-study-"))
    if any(out.glob("runs/*.json")):
        raise SystemExit(f"{out} already holds runs: the benchmark starts from an empty directory")
    runs = len(config.specs())
    print(f"study_wall: {runs} runs (protocol {', '.join(config.protocol)}), {config.episodes:,} episodes each, {workers} workers, "
          f"python {platform.python_version()}, {platform.machine()}, into {out}")

    wall0, cpu0 = time.perf_counter(), cpu_seconds()
    results = run_study(config, out, workers=workers)
    wall_runs, cpu_runs = time.perf_counter() - wall0, cpu_seconds() - cpu0
    t1 = time.perf_counter()
    base = baselines(iterations=config.iterations, heldout=config.heldout)["policies"]
    write_report(out, results, base, config.to_dict())
    wall_report = time.perf_counter() - t1

    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    per_run = [r["timing"]["peak_memory_mb"] for r in results]
    print(f"runs finished          {len(results)} of {runs}")
    print(f"wall time, runs        {wall_runs:8.1f} s   (target <= {TARGET_S:.0f} s: {'MET' if wall_runs <= TARGET_S else 'NOT MET'})")
    print(f"CPU time, runs         {cpu_runs:8.1f} s   ({cpu_runs / wall_runs:.2f} cores busy on average)")
    print(f"wall time, report      {wall_report:8.1f} s   (baselines, statistics, figures, report)")
    print(f"peak memory            driver {me:.0f} MB, largest worker {kids:.0f} MB, "
          f"largest run record {max(per_run):.0f} MB (per-process peak, shared by batched runs)")
    print(f"paper                  {PAPER_HOURS} h for 54 runs -> ratio {PAPER_HOURS * 3600 / wall_runs * 54 / runs:,.0f}x per run")
    print(f"report                 {out / 'report.html'}")


if __name__ == "__main__":
    main()

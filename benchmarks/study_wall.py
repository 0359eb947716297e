"""Wall time, CPU time and peak memory of the whole paper-scale study, from an empty directory.

    python benchmarks/study_wall.py [--scale paper] [--protocol held-out[,seen]] [--workers N] [--out DIR]
    python benchmarks/study_wall.py --modes eps,hab,ahab --tau 10,30,50      # the AHAB study + tau sweep
    python benchmarks/study_wall.py --ahab                                   # both, back to back, and their ratio

Target (issues 4 and 8): all 54 runs of the default study (3 methods x 2 modes x 9 seeds, protocol
held-out, 10,000 episodes each, 51 x 20 test episodes and 51 x 20 stress episodes) in at most
60 s on a 2-core machine. The paper: about 45 minutes per run,
40.5 hours in all. Statistics, figures and the report are timed separately; the baselines are
scored in a worker beside the runs, as ``rlbam study`` does (an older runner: after them), and
the report's modules load during the runs. ``benchmarks/study_command.py`` times the command itself,
start to exit.

Where the time goes (issue 23): the workers' CPU by part (start-up: a worker's imports before
its first job; pools: the training scene pools; DQL training; tabular training; evaluation),
then the report's wall time split into the baselines and the rest, and the rest by part (the
report's process waiting for the training pools that the completeness statistics rebuild, the
statistics, waiting for the figures, the documents) beside the CPU seconds of the figures and
pools in the report's workers (rlbam.study.parallel). Run it with
``PYTHONPATH=OLD/src`` to time an older commit (its runner reports no split).

Target (issue 13, docs/design.md#adaptive-habituation): the 81-run AHAB study (--modes
eps,hab,ahab) plus MOL's tau sweep (--tau 10,30,50: 18 more runs) within 2x the 54-run study's
wall time. ``--ahab`` times the two back to back, each from an empty directory, and prints the
load average beside them (the ratio is what to read on a shared machine).
"""

from __future__ import annotations

import argparse
import inspect
import os
import platform
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

from rlbam.study.grid import build_config
from rlbam.study.runner import default_workers, run_study

# The report's modules (matplotlib, scipy, statsmodels: ~1.7 s of imports) are imported where the
# report is written, not here: a spawned worker re-imports this script (multiprocessing's spawn
# runs the parent's main module), and would pay them on start-up for nothing.

PAPER_HOURS = 40.5
TARGET_S = 60.0
AHAB_MODES = ("eps", "hab", "ahab")
AHAB_TAUS = (10, 30, 50)
AHAB_RATIO = 2.0  # the AHAB study + sweep within 2x the 54-run study's wall time


def cpu_split() -> tuple[float, float]:
    """User + system CPU of this process (the driver) and of its finished children (the workers)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


def cpu_seconds() -> float:
    """User + system CPU of this process and of its finished children (the workers)."""
    return sum(cpu_split())


def timed_study(config, workers: int, out: Path | None) -> dict[str, Any]:
    """Run ``config`` from an empty directory and write its report; wall and CPU times."""
    out = out or Path(tempfile.mkdtemp(prefix="rlbam-study-"))
    if any(out.glob("runs/*.json")):
        raise SystemExit(f"{out} already holds runs: the benchmark starts from an empty directory")
    runs = len(config.specs())
    sweep = f", tau sweep {','.join(map(str, config.sweep_taus()))}" if config.sweep_taus() else ""
    print(f"study_wall: {runs} runs (protocol {', '.join(config.protocol)}, modes {','.join(config.modes)}{sweep}), "
          f"{config.episodes:,} episodes each, {workers} workers, python {platform.python_version()}, "
          f"{platform.machine()}, into {out}")
    load0 = os.getloadavg()
    parts: dict[str, float] = {}

    def add(job: dict[str, float]) -> None:
        for name, seconds in job.items():
            parts[name] = parts.get(name, 0.0) + seconds

    # an older runner (``PYTHONPATH=OLD/src``) reports no split: wall and CPU only; nor does it
    # score the baselines in a worker beside the runs, nor load the report's modules meanwhile, as
    # ``rlbam study`` now does: then both are timed after the runs, as that code's CLI did them
    parameters = inspect.signature(run_study).parameters
    split, beside = "phases" in parameters, "baselines" in parameters
    wall0, (driver0, workers0) = time.perf_counter(), cpu_split()
    loading = None
    if beside:
        from rlbam.study.parallel import import_in_background

        loading = import_in_background("rlbam.study.report")
    results = run_study(config, out, workers=workers, **({"phases": add} if split else {}),
                        **({"baselines": True} if beside else {}))
    driver1, workers1 = cpu_split()
    wall_runs, cpu_runs = time.perf_counter() - wall0, driver1 + workers1 - driver0 - workers0
    load1 = os.getloadavg()
    t1, cpu1 = time.perf_counter(), sum(cpu_split())
    if loading is not None:
        loading.join()
    if beside:
        from rlbam.files import jsonio
        from rlbam.study.runner import BASELINES_FILE

        base = jsonio.load(out / BASELINES_FILE)["policies"]
    else:
        from rlbam.learning.evaluation import baselines

        base = baselines(iterations=config.iterations, heldout=config.heldout, draws=getattr(config, "draws", 0))["policies"]
    from rlbam.study.report import write_report

    t2, cpu_baselines = time.perf_counter(), sum(cpu_split()) - cpu1
    report_parts: dict[str, float] = {}
    cpu_driver = time.process_time()
    report_cpu0 = cpu_split()
    # an older report (``PYTHONPATH=OLD/src``) takes no timings: its total only
    if "timings" in inspect.signature(write_report).parameters:
        write_report(out, results, base, config.to_dict(), timings=report_parts)
    else:
        write_report(out, results, base, config.to_dict())
    cpu_driver = time.process_time() - cpu_driver
    report_cpu = [b - a for a, b in zip(report_cpu0, cpu_split())]  # this process, its (reaped) workers
    wall_report = time.perf_counter() - t1
    wall_baselines, wall_write = t2 - t1, time.perf_counter() - t2
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    # run records (this code) or their dicts (an older one, PYTHONPATH=OLD/src)
    per_run = [r.timing.peak_memory_mb if hasattr(r, "timing") else r["timing"]["peak_memory_mb"] for r in results]
    print(f"runs finished          {len(results)} of {runs}")
    print(f"wall time, runs        {wall_runs:8.1f} s")
    print(f"CPU time, runs         {cpu_runs:8.1f} s   ({cpu_runs / wall_runs:.2f} cores busy on average; "
          f"workers {workers1 - workers0:.1f} s, driver {driver1 - driver0:.1f} s)")
    if parts:
        named = sum(parts.values())
        print("CPU time, by part      " + ", ".join(f"{name} {seconds:.1f} s" for name, seconds in sorted(
            parts.items(), key=lambda kv: -kv[1])) + f"; the rest {cpu_runs - named:.1f} s (driver, worker exits, packaging)")
    print(f"wall time, report      {wall_report:8.1f} s   (baselines {wall_baselines:.1f} s"
          + (" (scored in a worker beside the runs: their CPU is in the runs')" if beside else "")
          + f"; statistics, figures and report {wall_write:.1f} s)")
    print(f"wall time, in all      {wall_runs + wall_report:8.1f} s   (runs, baselines and report; CPU "
          f"{cpu_runs + sum(report_cpu) + cpu_baselines:.1f} s)")
    print(f"CPU time, report       {sum(report_cpu):8.1f} s   (statistics, figures and report: this process "
          f"{report_cpu[0]:.1f} s, its workers {report_cpu[1]:.1f} s)")
    if report_parts:
        p = report_parts
        workers = int(p.get("workers", 0))
        print(f"report, by part        wall: waiting for the training pools {p['waiting for the pools']:.1f} s, "
              f"statistics {p['statistics']:.1f} s, waiting for the figures {p['waiting for the figures']:.1f} s, "
              f"report.md/.html and statistics.json {p['documents']:.1f} s, the rest {p['start']:.1f} s")
        print(f"report, CPU            figures {p.get('cpu figures', 0.0):.1f} s, training pools {p.get('cpu pools', 0.0):.1f} s"
              + (f" (in {workers} forked workers)" if workers else " (in this process: no workers)")
              + f"; this process {cpu_driver:.1f} s" + (" (figures and pools included)" if not workers else ""))
    print(f"load average           {load0[0]:.2f} at the start, {load1[0]:.2f} at the end (1-minute; "
          f"{os.cpu_count()} cores)")
    print(f"peak memory            driver {me:.0f} MB, largest worker {kids:.0f} MB, "
          f"largest run record {max(per_run):.0f} MB (per-process peak, shared by batched runs)")
    print(f"paper                  {PAPER_HOURS} h for 54 runs -> ratio {PAPER_HOURS * 3600 / 54 / (wall_runs / runs):,.0f}x per run")
    print(f"report                 {out / 'report.html'}")
    return {"runs": runs, "wall": wall_runs, "cpu": cpu_runs, "report": wall_report, "parts": parts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", default="paper", help="study scale (default: paper)")
    parser.add_argument("--protocol", default=None, help="comma-separated protocols (default: the scale's, held-out)")
    parser.add_argument("--modes", default=None, help="comma-separated modes (default: eps,hab; eps,hab,ahab for AHAB)")
    parser.add_argument("--tau", default=None, help="a tau sweep beside the grid, e.g. 10,30,50 (default: none)")
    parser.add_argument("--ahab", action="store_true",
                        help="time the default study, then the AHAB study + tau sweep (eps,hab,ahab; 10,30,50), back to back")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: every core)")
    parser.add_argument("--out", type=Path, default=None, help="an empty study directory (default: a fresh temp dir, kept for its report)")
    args = parser.parse_args()

    protocol = tuple(p.strip() for p in args.protocol.split(",")) if args.protocol else None
    modes = tuple(m.strip() for m in args.modes.split(",")) if args.modes else None
    taus = tuple(int(t) for t in args.tau.split(",")) if args.tau else None
    workers = args.workers or default_workers()
    if not args.ahab:
        config = build_config(args.scale, protocol=protocol, modes=modes, tau_sweep=taus)
        t = timed_study(config, workers, args.out)
        if config.modes == tuple(build_config(args.scale).modes) and not config.sweep_taus():
            print(f"target                 <= {TARGET_S:.0f} s: {'MET' if t['wall'] <= TARGET_S else 'NOT MET'}")
        return
    if args.out is not None:
        raise SystemExit("--out: not with --ahab (two studies, each into a fresh temp dir)")
    plain = timed_study(build_config(args.scale, protocol=protocol), workers, None)
    print()
    ahab = timed_study(build_config(args.scale, protocol=protocol, modes=AHAB_MODES, tau_sweep=AHAB_TAUS), workers, None)
    ratio, cpu_ratio = ahab["wall"] / plain["wall"], ahab["cpu"] / plain["cpu"]
    print()
    print(f"AHAB + sweep vs default  {ahab['runs']} runs in {ahab['wall']:.1f} s wall / {ahab['cpu']:.1f} s CPU, against "
          f"{plain['runs']} runs in {plain['wall']:.1f} s / {plain['cpu']:.1f} s")
    print(f"ratio                    wall {ratio:.2f}x, CPU {cpu_ratio:.2f}x (target <= {AHAB_RATIO:.0f}x wall: "
          f"{'MET' if ratio <= AHAB_RATIO else 'NOT MET'})")


if __name__ == "__main__":
    main()

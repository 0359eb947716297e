"""Memory of ``rlbam validate --trials`` on a long robot log: streamed, ticks folded into trials.

Writes a robot decision log of N ticks (the ROS node's records with a truth, a new true target
every 2 s, perception dying for 2 s every 20 s), then measures the peak Python heap
(tracemalloc) of reading it with :func:`rlbam.validation.read_trials` against the previous
reading (the whole file read at once, one parsed trial kept per line), for two sizes: the
streamed peak should stay nearly flat in N (it grows with the trials, about N / 60 of them),
the previous one grows with the file.

    python benchmarks/validate_memory.py [--ticks 20000 200000]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import tracemalloc
from pathlib import Path

from rlbam.files import jsonio
from rlbam.validation import parse_trial, read_trials

TARGETS = ["person1", "person2", "person3"]


def write_log(path: Path, n: int) -> None:
    with open(path, "w") as out:
        for k in range(n):
            t = k / 30.0
            dead = (t % 20.0) >= 18.0
            truth = None if dead else TARGETS[int(t // 2.0) % 3]
            target = "environment" if dead else (truth if k % 7 else TARGETS[(k // 7) % 3])
            record = {"t": round(t, 6), "target": target, "action": 7 if dead else TARGETS.index(target),
                      "look_at": [1.0, 0.5, 1.6], "confidence": None if dead else 0.8, "margin": None if dead else 2.0,
                      "oversight": False, "source": "stale" if dead else "policy", "proposal": None if dead else target,
                      "tick": k + 1, "stamp": 1.7e9 + t, "frame_id": "base_link", "target_id": None,
                      "ids": {"a": 1, "b": 2, "c": 3}, "age_s": 0.6 if dead else 0.01, "truth": truth}
            out.write(json.dumps(record) + "\n")


def previous_reading(path: Path) -> int:
    """The reading before issue 21: the whole file at once, one parsed trial per line, kept."""
    data = path.read_bytes()
    kept = []
    for number, raw in enumerate(jsonio.split_lines(data), start=1):
        record = jsonio.loads(jsonio.decode_utf8(raw, line=number))
        if record["truth"] is None:
            record["truth"] = "environment"  # (the previous format had no null truth)
        kept.append(parse_trial(record, number, len(kept)))
    return len(kept)


def peak(fn) -> tuple[float, float, object]:
    tracemalloc.start()
    start = time.perf_counter()
    result = fn()
    elapsed = time.perf_counter() - start
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return top / 2**20, elapsed, result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, nargs="+", default=[20000, 200000])
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.ticks:
            path = Path(tmp) / f"log-{n}.jsonl"
            write_log(path, n)
            size = path.stat().st_size / 2**20
            new_mb, new_s, read = peak(lambda path=path: read_trials(path))
            old_mb, old_s, kept = peak(lambda path=path: previous_reading(path))
            print(f"{n:>8,} ticks ({size:6.1f} MiB): streamed peak {new_mb:7.2f} MiB in {new_s:5.2f} s "
                  f"({len(read.results)} trials); previous {old_mb:8.2f} MiB in {old_s:5.2f} s ({kept} trials, one per tick); "
                  f"ratio previous/streamed {old_mb / new_mb:5.1f}x")


if __name__ == "__main__":
    main()

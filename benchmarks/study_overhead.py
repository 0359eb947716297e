"""CPU time of a study's work outside training and evaluation, against another checkout's code in
the same run (issue 23): the driver's storing of each finished run, the baselines job, the kernel
warm-up of ``rlbam study`` and the report's training-pool keys.

    python benchmarks/study_overhead.py [--runs /work/ref/paper] [--previous /tmp/old/src] [--rounds 1]

Each part runs in a fresh process per code (``PYTHONPATH=SRC``), and its CPU is that process's
(``time.process_time``) or, for the warm-up, its forked child's:

* **store**: what ``run_study``'s driver does with each finished run of a paper-scale study
  (the records of ``RUNS/runs`` and their checkpoints, handed over as a worker hands them: a
  pickled record dict and the checkpoint's bytes): unpickle, ``runner._store`` (checkpoint,
  CSV, record file) and the record it keeps (this code: the one ``_store`` returns; older code:
  ``store.read`` of the file just written), into a temp directory;
* **baselines**: ``baselines_job`` of the paper scale's settings (what one worker scores beside
  the runs);
* **warm-up**: ``rlbam.study.parallel.warm_kernels_in_background`` with numba's cache warm (by
  an untimed process first), started as ``rlbam study``'s driver starts it, numba not imported
  yet: the CPU of the forked process, if one is started;
* **pool keys**: ``completeness.pool_keys`` of the study's 9 training pools read from a pool
  cache folder (what the report's workers do), the folder filled by an untimed process first.

Every part's result is hashed and compared between the codes: the kept records, baselines.json's
content and the pools' keys must be equal. ``--rounds N`` keeps each code's least CPU per part.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r'''
import hashlib, json, pickle, sys, tempfile, time
from pathlib import Path
part, runs = sys.argv[1], Path(sys.argv[2])

def digest(text):
    return hashlib.sha256(text.encode()).hexdigest()[:16]

if part == "store":
    from rlbam.files import jsonio
    from rlbam.files.run_record import RESULTS_HASH, RunRecord
    from rlbam.files.run_store import RunStore, spec_of
    from rlbam.study.runner import _store
    blobs = []
    for path in sorted((runs / "runs").glob("*.json")):
        data = jsonio.load(path)
        data.pop(RESULTS_HASH)
        record = RunRecord.from_dict(data, path)
        checkpoint = (runs / "agents" / (path.stem + ".npz")).read_bytes()
        blobs.append((spec_of(record), pickle.dumps({"record": record.to_dict(), "checkpoint": checkpoint})))
    store = RunStore(tempfile.mkdtemp(prefix="rlbam-overhead-"))
    t0 = time.process_time()
    kept = []
    for spec, blob in blobs:
        result = pickle.loads(blob)
        record = _store(store, spec, result)
        kept.append(record if record is not None else store.read(spec))
    cpu = time.process_time() - t0
    # what a reader finds: every record's fields, timing and provenance included (they are the files')
    same = digest(jsonio.dumps([r.to_dict() for r in kept], nonfinite="null", sort_keys=True))
elif part == "baselines":
    from rlbam.files import jsonio
    from rlbam.study.grid import build_config
    from rlbam.study.runner import baseline_settings, baselines_job
    import numba  # noqa: F401  (a worker has paid numba's start-up for DQL's Adam)
    settings = baseline_settings(build_config("paper"))
    t0 = time.process_time()
    data = baselines_job(settings)
    cpu = time.process_time() - t0
    same = digest(jsonio.dumps(data, nonfinite="null", sort_keys=True))
elif part == "warm-up" and sys.argv[3] == "fill":  # numba's cache warm (and marked, where the code marks it)
    from rlbam.learning import kernels
    kernels.warm()
    cpu, same = 0.0, ""
elif part == "warm-up":  # as rlbam study's driver starts it: numba not imported here
    import resource
    from rlbam.study.parallel import warm_kernels_in_background
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.process_time()
    process = warm_kernels_in_background()
    if process is not None:
        process.join()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = time.process_time() - t0 + after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    same = "started" if process is not None else "none"
else:  # pool keys: argv[3] the cache folder, argv[4] "fill" (untimed) or "time"
    from rlbam.envs import pool_cache
    from rlbam.study import completeness
    from rlbam.study.runner import load_study
    pool_cache.use(sys.argv[3])
    _, _, records = load_study(runs)
    jsons = completeness.pool_jsons(records)
    t0 = time.process_time()
    keys = [sorted(completeness.pool_keys(js)) for js in jsons]
    cpu = time.process_time() - t0
    same = digest(json.dumps(keys))
print(json.dumps({"cpu": cpu, "same": same}))
'''

PARTS = ("store", "baselines", "warm-up", "pool keys")


def measure(src: Path, part: str, runs: Path, *extra: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, part, str(runs), *extra], env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=Path("/work/ref/paper"), help="a finished paper-scale study")
    ap.add_argument("--previous", type=Path, default=None, help="the src/ of the code to compare with")
    ap.add_argument("--rounds", type=int, default=1, help="measure the codes alternately this many times; least CPU kept")
    args = ap.parse_args()
    here = Path(__file__).resolve().parents[1] / "src"
    codes = ([("previous", args.previous)] if args.previous else []) + [("this", here)]
    best: dict[tuple[str, str], dict] = {}
    with tempfile.TemporaryDirectory(prefix="rlbam-overhead-pools-") as tmp:
        caches = {name: Path(tmp) / name for name, _ in codes}  # a code's own pools (the cache key holds its code)
        for name, src in codes:  # untimed: the pools cached, numba's cache warm
            measure(src, "pool keys", args.runs, str(caches[name]), "fill")
            measure(src, "warm-up", args.runs, "fill")
        for _ in range(args.rounds):
            for part in PARTS:
                for name, src in codes:
                    r = measure(src, part, args.runs, *((str(caches[name]), "time") if part == "pool keys" else ("time",)))
                    if (name, part) not in best or r["cpu"] < best[name, part]["cpu"]:
                        best[name, part] = r
    for name, src in codes:
        split = ", ".join(f"{part} {best[name, part]['cpu']:.2f} s" for part in PARTS)
        print(f"{name:>8}: {split}; in all {sum(best[name, p]['cpu'] for p in PARTS):.2f} s  [{src}]")
    if args.previous:
        ratios = ", ".join(f"{p} {best['previous', p]['cpu'] / max(best['this', p]['cpu'], 1e-9):.2f}x" for p in PARTS)
        before, after = (sum(best[n, p]["cpu"] for p in PARTS) for n in ("previous", "this"))
        print(f"   ratio: {before / max(after, 1e-9):.2f}x less CPU ({ratios})")
        differ = [p for p in PARTS if p != "warm-up" and best["previous", p]["same"] != best["this", p]["same"]]
        print("   results: " + ("the same for both codes (records kept, baselines, pools' keys)" if not differ
                                 else f"DIFFER: {', '.join(differ)}"))
        if differ:
            sys.exit("study_overhead: the codes' results differ")


if __name__ == "__main__":
    main()

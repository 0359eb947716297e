"""Running a study: the grid's pending runs on local worker processes or a Ray cluster.

Every run is trained under its protocol (docs/design.md#study-protocols) and scored on the test
set, the stress set and fresh held-out scenes. Work is split into *jobs*: the DQL runs are spread over the workers, each worker training its
share in lockstep with stacked weights (``training.train_many``, identical to training each run
alone); the VQL runs make one job and the MOL runs another, each trained in the tabular lockstep. A job trains, evaluates (51 test states x
``iterations``, plus ``heldout`` fresh scenes) and returns its results; the driver writes each
run's checkpoint and then its run file (atomically: the run file is the completion mark).
The study's baselines (``baselines=True``) are one more job, handed out after the runs': they depend
on no run, so a worker computes them while the others finish (docs/design.md#the-reports-time).
Killing a study at any point loses only the runs in flight; the same command resumes it.
One study writes a directory at a time (a lock), leftovers of a killed write are removed on
resume, damaged run files are named and recomputed, SIGINT/SIGTERM/SIGHUP stop the workers too, and a
worker whose driver died (SIGKILL) ends itself (:mod:`rlbam.study.orphans`).

Every run depends only on its own config and seed, so the local and Ray backends give the same
numbers.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rlbam.files import jsonio
from rlbam.agents.registry import LEARNERS, LearnerSpec, extra_learners, learner_spec, register
from rlbam.agents.replay import THREAD_VARS
from rlbam.files.atomic_io import write_json
from rlbam.files.run_record import RunRecord
from rlbam.study.grid import StudyConfig
from rlbam.study.lock import remove_stale_parts, signals_interrupt, study_lock
from rlbam.study.orphans import watch_parent
from rlbam.study.parallel import exit_without_collecting
from rlbam.files.run_store import RunSpec, RunStore

BACKENDS = ("local", "ray")
STUDY_FILE = "study.json"
BASELINES_FILE = "baselines.json"
#: Where a study's workers keep the simulator scene pools they build, for each other
#: (:mod:`rlbam.envs.pool_cache`; docs/design.md#scene-pool-cache). Safe to delete.
POOL_CACHE = Path("cache") / "pools"


@dataclass
class StudyProgress:
    """What the progress display sees whenever something changes."""

    total: int
    done: int  # finished (including those found already on disk)
    skipped: int  # found on disk from an earlier invocation
    running: int
    elapsed: float

    @property
    def left(self) -> int:
        return self.total - self.done - self.running


def _pool_seed(spec: RunSpec) -> int:
    """The seed of the run's training scene pool (its held-out scenes come from the run seed)."""
    pool = spec.config["train"].get("pool_seed")
    return spec.seed if pool is None else pool


def plan_jobs(specs: list[RunSpec], workers: int) -> list[list[RunSpec]]:
    """The runs of learners that batch (DQL: the registry's ``batches``) split into ``workers`` lockstep groups of near-equal size, each seed's runs kept
    together where the sizes allow (a worker builds a seed's scene pools once for all the runs
    it serves); the other runs make one job per method, every seed in it, so that a job's
    tabular runs train in one lockstep (docs/design.md#tabular-lockstep): the more rows, the
    cheaper each row's step. The grouping changes no number: a run trains alike alone and in
    any lockstep group."""
    workers = max(1, workers)
    dql = sorted((s for s in specs if learner_spec(s.method).batches), key=lambda s: (_pool_seed(s), s.seed))  # stable
    groups, start = [], 0
    for i in range(workers):
        size = len(dql) // workers + (i < len(dql) % workers)
        groups.append(dql[start:start + size])
        start += size
    by_method: dict[str, list[RunSpec]] = {}
    for s in specs:
        if not learner_spec(s.method).batches:
            by_method.setdefault(s.method, []).append(s)
    rest = list(by_method.values())
    return [g for g in groups if g] + rest


def baseline_settings(config: StudyConfig) -> dict[str, Any]:
    """The arguments of :func:`baselines_job` for a study: its test episodes, held-out frames and
    draws, and a lab's profile and scene file, which score the baselines too
    (docs/design.md#own-scenes). The profile as the config holds it (its name or its tables: a
    profile object does not pickle), resolved where the baselines are scored."""
    return {"iterations": config.iterations, "seed": 0, "heldout": config.heldout, "draws": config.draws,
            "profile": (config.env or {}).get("profile", "paper"),
            "scene_file": config.env.get("scene_file") if config.scenes == "file" else None}


def baselines_job(settings: dict[str, Any]) -> dict[str, Any]:
    """The study's baselines (what ``baselines.json`` holds), in a worker or in the driver."""
    from rlbam.learning.evaluation import baselines
    from rlbam.world.profile_file import profile_of_env

    return baselines(**{**settings, "profile": profile_of_env({"profile": settings["profile"]})})


_STARTED = [False]  # whether this process has run a job (its first job also reports the start-up)


def run_job(specs: list[RunSpec], learners: Sequence[LearnerSpec] = (),
            pool_cache: str | None = None) -> list[dict[str, Any]]:
    """Train, evaluate and package one job's runs (runs in a worker process or a Ray task):
    each run's record (as its file's content) and its checkpoint's bytes. The first entry also
    carries ``"phases"``: the job's CPU seconds per part (start-up, the worker's imports before
    its first job; pools; DQL or tabular training; evaluation), what ``benchmarks/study_wall.py`` prints.
    ``learners``: the learners the driver registered beyond the built-in ones (a spawned worker
    starts with the built-in registry), registered here first. ``pool_cache``: the folder where
    the study's processes share their simulator pools (used only if it exists here: a Ray node
    without the driver's disk builds its own)."""
    cpu0 = time.process_time()
    phases = {"start-up": 0.0 if _STARTED[0] else cpu0}
    _STARTED[0] = True
    for extra in learners:
        if extra.method not in LEARNERS:
            register(extra)
    from rlbam.envs import pool_cache as pools
    from rlbam.learning.training import TrainConfig, checkpoint_bytes, evaluate_run, make_env, train_many

    before = pools.folder()
    pools.use(pool_cache if pool_cache is not None and Path(pool_cache).is_dir() else None)
    try:
        configs = [TrainConfig.from_dict(s.config["train"]) for s in specs]
        for c in configs:  # the training scene pools, built (or found in this process's or the disk cache) once
            make_env(c)
        cpu1 = time.process_time()
        results = train_many(configs)
        cpu2 = time.process_time()
        out = []
        for spec, result in zip(specs, results):
            evaluate_run(result, iterations=spec.config["iterations"], seed=spec.seed, heldout=spec.config["heldout"],
                         stress=spec.config.get("stress", False), draws=spec.config.get("draws", 0))
            out.append({"record": result.record(spec).to_dict(), "checkpoint": checkpoint_bytes(result.agent)})
    finally:
        pools.use(before)
    kind = "DQL training" if all(learner_spec(s.method).batches for s in specs) else "tabular training"
    phases.update({"pools": cpu1 - cpu0, kind: cpu2 - cpu1,
                   "evaluation": time.process_time() - cpu2})
    if out:
        out[0]["phases"] = phases
    return out


def _local_executor(workers: int) -> ProcessPoolExecutor:
    # One thread per worker, set before a worker imports numpy: two threads per process
    # collapse when the other core is busy.
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    # spawn, not fork: the driver runs a live display thread, and forking threads is unsafe;
    # watch_parent: a worker ends when the driver dies, however it dies (no orphans)
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=_start_worker, initargs=(os.getpid(),))


def _start_worker(parent: int) -> None:
    """A local worker's start: it ends with its driver, and ends quickly (the driver waits for
    its exit, which the final garbage collections made a second long)."""
    watch_parent(parent)
    exit_without_collecting()


class _RayExecutor:
    """The same submit/result interface on Ray (``ray`` is an optional extra)."""

    def __init__(self, workers: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise RuntimeError("backend: 'ray' needs the ray extra: pip install -e '.[ray]'") from None
        self.ray = ray
        env = {"env_vars": {var: "1" for var in THREAD_VARS}}
        if address:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env, log_to_driver=False)
        self._remote = ray.remote(num_cpus=1)(run_job)

    def submit(self, specs: list[RunSpec], pool_cache: str | None = None) -> Any:
        return self._remote.remote(specs, extra_learners(), pool_cache)

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self.ray.remote(num_cpus=1)(fn).remote(*args)

    def wait(self, pending: list[Any], timeout: float) -> tuple[list[Any], list[Any]]:
        done, rest = self.ray.wait(pending, num_returns=1, timeout=timeout)
        return done, rest

    def result(self, ref: Any) -> list[dict[str, Any]]:
        return self.ray.get(ref)

    def shutdown(self) -> None:
        self.ray.shutdown()


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_study(
    config: StudyConfig,
    study_dir: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    progress: Callable[[StudyProgress], None] | None = None,
    warn: Callable[[str], None] | None = None,
    phases: Callable[[dict[str, float]], None] | None = None,
    baselines: bool = False,
) -> list[RunRecord]:
    """Run every pending run of ``config`` into ``study_dir``; return all the study's run records (in the grid's order).
    ``phases`` hears each finished job's CPU seconds per part (:func:`run_job`). ``baselines``:
    also score the study's baselines (:func:`baseline_settings`) into ``study_dir/baselines.json``,
    in a worker after the runs' jobs are handed out (in this process when no run is pending).

    Holds the directory's lock throughout (a second study there raises
    :class:`~rlbam.study.lock.StudyLockedError`); SIGINT and SIGTERM raise
    :class:`~rlbam.study.lock.StudyInterrupted` after the workers are stopped. ``warn`` hears
    of every damaged run file (it is recomputed)."""
    with study_lock(study_dir), signals_interrupt():
        remove_stale_parts(study_dir)
        return _run_study_locked(config, study_dir, workers=workers, backend=backend, address=address,
                                 progress=progress, warn=warn, phases=phases, baselines=baselines)


def _run_study_locked(
    config: StudyConfig,
    study_dir: str | Path,
    *,
    workers: int | None,
    backend: str,
    address: str | None,
    progress: Callable[[StudyProgress], None] | None,
    warn: Callable[[str], None] | None,
    phases: Callable[[dict[str, float]], None] | None = None,
    baselines: bool = False,
) -> list[RunRecord]:
    if backend not in BACKENDS:
        raise ValueError(f"backend: must be one of {', '.join(BACKENDS)} (got {backend!r})")
    workers = workers or default_workers()
    if workers < 1:
        raise ValueError(f"workers: must be >= 1 (got {workers!r})")
    study_dir = Path(study_dir)
    store = RunStore(study_dir)
    specs = config.specs()
    write_json(study_dir / STUDY_FILE, {"config": config.to_dict(), "runs": [s.filename for s in specs]})
    # every run file read once (as store.pending and store.records would read them): the runs
    # done before are kept, those done here as they are written (the record a read would give)
    stored = {s.filename: store.read(s) for s in specs}
    pending = [s for s in specs if stored[s.filename] is None]
    _report_problems(store, warn, "recomputed")
    skipped = len(specs) - len(pending)
    start = time.perf_counter()
    done = skipped
    running = 0

    def report() -> None:
        if progress is not None:
            progress(StudyProgress(len(specs), done, skipped, running, time.perf_counter() - start))

    report()
    settings = baseline_settings(config) if baselines else None
    if pending:
        jobs = plan_jobs(pending, workers)
        cache = study_dir / POOL_CACHE
        cache.mkdir(parents=True, exist_ok=True)
        if backend == "local":
            executor: Any = _local_executor(min(workers, len(jobs) + (settings is not None)))
        else:
            executor = _RayExecutor(workers, address)
        finished_cleanly = False
        try:
            if backend == "local":
                futures: dict[Any, list[RunSpec]] = {executor.submit(run_job, job, extra_learners(), str(cache)): job
                                                     for job in jobs}
            else:
                futures = {executor.submit(job, str(cache)): job for job in jobs}
            # submitted last, so a worker takes it when the runs' jobs are all handed out; not in
            # `futures`, whose first `workers` entries are the runs in flight
            side = None if settings is None else (executor.submit(baselines_job, settings) if backend == "local"
                                                  else executor.call(baselines_job, settings))
            in_flight: Any = list(futures)  # a list of futures (local) or of Ray object refs
            finished: Any
            while in_flight:
                # every job starts on a free worker in submission order: the first `workers` run
                running = sum(len(futures[f]) for f in in_flight[:workers])
                report()
                if backend == "local":
                    finished, rest = wait(in_flight, timeout=0.5, return_when=FIRST_COMPLETED)
                    finished, in_flight = list(finished), [f for f in in_flight if f in rest]
                else:
                    finished, in_flight = executor.wait(in_flight, timeout=0.5)
                for fut in finished:
                    results = fut.result() if isinstance(fut, Future) else executor.result(fut)
                    if phases is not None and results and "phases" in results[0]:
                        phases(results[0]["phases"])
                    for spec, result in zip(futures[fut], results):
                        # kept as a later read of its file gives it (RunStore.saved), not read back
                        stored[spec.filename] = _store(store, spec, result)
                        done += 1
            if side is not None:
                running = 0
                report()
                _write_baselines(study_dir, side.result() if backend == "local" else executor.result(side))
            finished_cleanly = True
        finally:
            if backend == "local":
                # on success wait for the workers to exit (so their CPU time is accounted);
                # on an interrupt drop what is queued, stop the running workers and leave at once
                if not finished_cleanly:
                    _stop_workers(executor)
                executor.shutdown(wait=finished_cleanly, cancel_futures=not finished_cleanly)
            else:
                executor.shutdown()
    elif settings is not None:
        _write_baselines(study_dir, baselines_job(settings))
    running = 0
    report()
    return [r for r in (stored[s.filename] for s in specs) if r is not None]


def _write_baselines(study_dir: Path, data: dict[str, Any]) -> None:
    write_json(study_dir / BASELINES_FILE, data, nonfinite="null")


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes (Python 3.11's pool has no public way to)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)
        if process.is_alive():
            process.kill()
            process.join(timeout=5)


def _report_problems(store: RunStore, warn: Callable[[str], None] | None, what: str) -> None:
    for path, reason in sorted(store.problems.items()):
        if warn is not None:
            warn(f"{path}: {reason}; {what}")


def _store(store: RunStore, spec: RunSpec, result: dict[str, Any]) -> RunRecord:
    """The checkpoint and the series CSV first, then the run record: the record marks the run
    complete. Returns the record as the store reads it back."""
    record = RunRecord.from_dict(result["record"], spec.filename)
    return store.saved(spec, record, result["checkpoint"])[1]


def load_study(study_dir: str | Path, warn: Callable[[str], None] | None = None,
               ) -> tuple[StudyConfig, list[RunSpec], list[RunRecord]]:
    """The config, the grid and the finished results of a study directory (stored data only);
    a damaged run file is left out and named to ``warn``. A bad ``study.json`` is a ValueError."""
    study_dir = Path(study_dir)
    config = load_study_config(study_dir)
    specs = config.specs()
    store = RunStore(study_dir)
    results = store.records(specs)
    _report_problems(store, warn, "left out (rlbam study on this directory recomputes it)")
    return config, specs, results


def load_study_config(study_dir: str | Path) -> StudyConfig:
    """The config of a study directory (its ``study.json``; a bad one is a ValueError)."""
    study_dir = Path(study_dir)
    path = study_dir / STUDY_FILE
    try:
        data = jsonio.load(path)
    except (FileNotFoundError, NotADirectoryError):
        raise FileNotFoundError(f"study: {study_dir} holds no {STUDY_FILE}; is it a study directory?") from None
    except OSError as exc:
        raise ValueError(f"study: cannot read {path} ({exc.strerror or exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise ValueError(f"study: {path} is not a study record (no config object); re-run rlbam study to rewrite it")
    try:
        config = StudyConfig.from_dict(data["config"])
    except (TypeError, KeyError) as exc:
        raise ValueError(f"study: {path}: config: {exc}") from None
    return config

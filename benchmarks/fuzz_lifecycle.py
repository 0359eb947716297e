"""The attacks of issue 18 as areas of ``benchmarks/fuzz.py`` (run them through it:
``python benchmarks/fuzz.py --areas models,orphans,stops,outputs,settings,clock``).

=========  ===========================================================================
models     SB3 zips with a pickled payload in every ``:serialized:`` field and as
           ``policy.pth`` (a payload that runs creates a file: counted as lost), policy
           files declaring huge layers, too many layers or parameters, a FIFO as the
           policy of ``run``, ``validate``, ``evaluate`` and ``export``
orphans    the study driver alone (not its group) killed with SIGKILL and with SIGHUP
           mid-study: any worker alive 10 s later counts, and the rerun must complete
stops      ``rlbam run`` with a quiet stdin stopped at --seconds and by SIGINT, SIGTERM,
           SIGHUP: an abort, a non-zero exit, a last line that is not the whole stats
           record, or stats that disagree with the lines written all count
outputs    a sink that is the log, two runs on one log, a symlinked lock, cleanup through
           a symlinked folder, a killed train's temp files, decisions lost to /dev/full
settings   bad study TOML keys, types, ranges and seeds: each must be one ``error:`` line
           naming the key, before anything is written
clock      a replay stamped backwards and a NaN policy: a frozen gaze or a fixed point
           counts
=========  ===========================================================================
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import os
import pickle
import signal
import subprocess
import time
import zipfile
from pathlib import Path

import numpy as np

from fuzz import RLBAM, Row, _alive, _children, cleanly_refused, cli, random_policy, run_process

AREAS = ("models", "orphans", "stops", "outputs", "settings", "clock")


def _wait_for(condition, limit: float) -> bool:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


# ----------------------------------------------------------------------------- models


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _sb3_zip(path: Path, marker: Path, field: str | None, weights_payload: bool) -> Path:
    import torch

    def ser(name: str) -> str:
        return base64.b64encode(pickle.dumps(_Payload(marker) if name == field or field == "*" else 0)).decode()

    data = {
        "policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": ser("policy_class"),
                         "__module__": "stable_baselines3.dqn.policies"},
        "policy_kwargs": {":type:": "<class 'dict'>", ":serialized:": ser("policy_kwargs"), "net_arch": [32]},
        "observation_space": {":type:": "<class 'gymnasium.spaces.box.Box'>", ":serialized:": ser("observation_space"),
                              "_shape": [131], "dtype": "float32"},
        "action_space": {":type:": "<class 'gymnasium.spaces.discrete.Discrete'>", ":serialized:": ser("action_space"),
                         "n": "8"},
        "lr_schedule": {":type:": "<class 'x'>", ":serialized:": ser("lr_schedule")},
        "exploration_schedule": {":type:": "<class 'x'>", ":serialized:": ser("exploration_schedule")},
        "train_freq": {":type:": "<class 'x'>", ":serialized:": ser("train_freq")},
    }
    g = torch.Generator().manual_seed(0)
    state = {"q_net.q_net.0.weight": torch.randn(32, 131, generator=g), "q_net.q_net.0.bias": torch.zeros(32),
             "q_net.q_net.2.weight": torch.randn(8, 32, generator=g), "q_net.q_net.2.bias": torch.zeros(8)}
    if weights_payload:
        state["q_net.q_net.0.weight"] = _Payload(marker)  # type: ignore[assignment]
    buffer = io.BytesIO()
    torch.save(state, buffer)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
        zf.writestr("policy.pth", buffer.getvalue())
    return path


def _declaring(path: Path, shapes: dict[str, tuple[int, ...]], meta: dict) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, shape in shapes.items():
            fh = io.BytesIO()
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f4", "fortran_order": False, "shape": shape})
            zf.writestr(f"{name}.npy", fh.getvalue())
        fh = io.BytesIO()
        np.save(fh, np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        zf.writestr("meta.npy", fh.getvalue())
    return path


def area_models(tmp: Path, bar) -> Row:
    from rlbam.agents.policy_file import FORMAT, SET_FORMAT, SET_PARAM_NAMES
    from rlbam.world.scene import TARGETS, targets

    row = Row("model files are data (SB3 pickles, huge layers, FIFO)")
    fields = ["policy_class", "policy_kwargs", "observation_space", "action_space", "lr_schedule",
              "exploration_schedule", "train_freq", "*"]
    task = bar.add_task("model files", total=len(fields) + 9)
    for i, field in enumerate(fields + [None]):
        marker = tmp / f"pwned-{i}"
        model = _sb3_zip(tmp / f"m{i}.zip", marker, field, weights_payload=field is None)
        result = cli(row, ["export", "--from-sb3", str(model), "--out", str(tmp / f"p{i}.npz")])
        if marker.exists():
            row.lose(f"--from-sb3 ran the pickled payload in {field or 'policy.pth'}")
        elif result is not None:
            if field is None:
                cleanly_refused(row, result, "--from-sb3 with a pickled policy.pth", must_name="weights_only")
            elif result.exit_code != 0:
                row.bad(f"--from-sb3 refused a valid model whose {field} pickle it must ignore: {result.output[-200:]}")
        bar.advance(task)
    mlp = {"format": FORMAT, "targets": list(TARGETS)}
    huge = [
        ({"W0": (131, 2_000_000), "b0": (2_000_000,)}, mlp),
        ({**{f"W{i}": (8, 8) for i in range(40)}, **{f"b{i}": (8,) for i in range(40)}}, mlp),
        ({"W0": (131, 4096), "b0": (4096,), "W1": (4096, 4096), "b1": (4096,), "W2": (4096, 8), "b2": (8,)}, mlp),
        ({k: (100_000, 100_000) for k in SET_PARAM_NAMES},
         {"format": SET_FORMAT, "targets": list(targets(12)), "max_persons": 12}),
    ]
    for j, (shapes, meta) in enumerate(huge):
        path = _declaring(tmp / f"huge{j}.npz", shapes, meta)
        result = cli(row, ["run", "--policy", str(path), "--source", "-", "--seconds", "1"], 60, input=b"")
        if result is not None and cleanly_refused(row, result, f"a policy declaring {list(shapes.items())[0]}"):
            if "at most" not in result.output:
                row.bad(f"huge policy {j}: the refusal does not name the ceiling: {result.output[-200:]}")
        bar.advance(task)
    fifo = tmp / "policy-fifo.npz"
    os.mkfifo(fifo)
    for args in (["run", "--policy", str(fifo), "--source", "-", "--seconds", "1"],
                 ["validate", "--policy", str(fifo)],
                 ["evaluate", str(fifo), "--iterations", "1", "--heldout", "0"],
                 ["export", str(fifo), "--out", str(tmp / "x.npz")]):
        result = cli(row, args, 20, input=b"")
        if result is not None:
            cleanly_refused(row, result, f"rlbam {args[0]} with a FIFO as the policy")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- orphans


def _index_lock() -> Path | None:
    """The ``index.lock`` of the git checkout rlbam runs from (None when it runs from no checkout):
    a killed study must not leave it behind (docs/design.md#identical-numbers, provenance)."""
    import rlbam

    out = subprocess.run(["git", "--no-optional-locks", "-C", str(Path(rlbam.__file__).parent), "rev-parse",
                          "--absolute-git-dir"], capture_output=True, text=True)
    return Path(out.stdout.strip()) / "index.lock" if out.returncode == 0 and out.stdout.strip() else None


def area_orphans(tmp: Path, bar) -> Row:
    row = Row("orphaned workers (driver alone killed)")
    lock = _index_lock()
    toml = tmp / "s.toml"
    toml.write_text("[study]\niterations = 1\nheldout = 0\n")
    task = bar.add_task("driver killed alone", total=2)
    for sig in (signal.SIGKILL, signal.SIGHUP):
        out = tmp / f"study-{sig.name}"
        cmd = RLBAM + ["study", "--scale", "quick", "--seeds", "0", "--episodes", "300", "--workers", "2",
                       "--no-report", "--config", str(toml), "--out", str(out)]
        row.tried += 1
        driver = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        workers: set[int] = set()
        try:
            if not _wait_for(lambda workers=workers, driver=driver, out=out: len(workers.update(_children(driver.pid)) or workers) >= 2
                             and (out / "study.json").exists(), 120):
                row.bad(f"{sig.name}: the study did not start two workers")
                continue
            locked_before = lock is not None and lock.exists()  # the user's own git at work: not ours
            os.kill(driver.pid, sig)  # the driver alone
            driver.wait(timeout=30)
            if lock is not None and not locked_before and lock.exists():
                row.lose(f"{sig.name}: the killed study left {lock} behind (the checkout's next git commit fails)")
            if not _wait_for(lambda workers=workers: not any(_alive(p) for p in workers), 10):
                row.lose(f"{sig.name}: workers {sorted(p for p in workers if _alive(p))} outlived the driver by > 10 s")
        finally:
            for p in workers:
                if _alive(p):
                    os.kill(p, signal.SIGKILL)
            if driver.poll() is None:
                driver.kill()
        resumed = run_process(row, cmd, 600)
        if resumed is not None:
            runs = sorted(p.name for p in (out / "runs").glob("*.json"))
            if resumed.returncode != 0 or len(runs) != 6:
                row.lose(f"{sig.name}: the rerun exited {resumed.returncode} with {len(runs)} of 6 runs")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- stops


def _check_run_log(row: Row, log: Path, what: str, sink: Path | None = None) -> dict | None:
    try:
        text = log.read_text()
        records = [json.loads(line) for line in text.splitlines()]
    except (OSError, ValueError) as exc:
        row.lose(f"{what}: the log is not whole JSON lines ({exc})")
        return None
    if not text.endswith("\n") or not records or records[-1].get("event") != "stats":
        row.lose(f"{what}: the last log line is not the stats record")
        return None
    stats = records[-1]
    decisions = sum(1 for r in records if r.get("event") == "decision")
    if stats["ticks"] != decisions:
        row.bad(f"{what}: stats say {stats['ticks']} ticks, the log holds {decisions} decisions")
    if sink is not None and sink.exists() and len(sink.read_text().splitlines()) != stats["ticks"]:
        row.bad(f"{what}: stats say {stats['ticks']} ticks, the sink holds {len(sink.read_text().splitlines())}")
    return stats


def area_stops(tmp: Path, bar) -> Row:
    policy = random_policy().save(tmp / "policy.npz")
    row = Row("`rlbam run` stops (quiet stdin, signals)")
    task = bar.add_task("run stops", total=3 * 4)
    for rep in range(3):
        for how in ("seconds", signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            name = how if isinstance(how, str) else how.name
            log, sink = tmp / f"log-{name}-{rep}.jsonl", tmp / f"sink-{name}-{rep}.jsonl"
            cmd = RLBAM + ["run", "--policy", str(policy), "--source", "-", "--sink", str(sink), "--log", str(log)]
            if how == "seconds":
                cmd += ["--seconds", "1"]
            read, write = os.pipe()  # stdin: open and silent to the end
            row.tried += 1
            proc = subprocess.Popen(cmd, stdin=read, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            os.close(read)
            try:
                if how != "seconds":
                    if not _wait_for(lambda log=log: log.exists() and log.read_text().count('"decision"') >= 5, 60):
                        row.bad(f"{name}: the run did not start deciding")
                    proc.send_signal(how)
                try:
                    _, err = proc.communicate(timeout=60)
                except subprocess.TimeoutExpired:
                    row.hang(f"rlbam run stopped by {name}: no exit within 60 s")
                    continue
            finally:
                os.close(write)
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            if b"Fatal Python error" in err or b"Traceback" in err:
                row.traceback(f"rlbam run stopped by {name}: {err.decode(errors='replace')[-300:]}")
            elif proc.returncode != 0:
                row.bad(f"rlbam run stopped by {name}: exit {proc.returncode} (documented: 0)")
            stats = _check_run_log(row, log, f"stopped by {name}", sink)
            if stats is not None and how != "seconds" and stats.get("stopped_by") != name:
                row.bad(f"stopped by {name}: the stats say stopped_by {stats.get('stopped_by')!r}")
            bar.advance(task)
    return row


# ----------------------------------------------------------------------------- outputs


def area_outputs(tmp: Path, bar) -> Row:
    from rlbam.study.lock import StudyLockedError, remove_stale_parts, study_lock

    policy = random_policy().save(tmp / "policy.npz")
    row = Row("outputs never destroy data")
    task = bar.add_task("outputs", total=6)
    run = ["run", "--policy", str(policy), "--source", "sim:departure_reentry", "--lockstep"]
    same = tmp / "same.jsonl"
    for sink, log in ((same, same), (tmp / "x" / ".." / "same.jsonl", same)):
        (tmp / "x").mkdir(exist_ok=True)
        cleanly_refused(row, cli(row, run + ["--sink", str(sink), "--log", str(log)]), "--sink equal to --log", "--log")
    bar.advance(task)
    # two live runs on one log: the second is refused and the first's log stays whole
    shared = tmp / "shared.jsonl"
    row.tried += 1
    first = subprocess.Popen(RLBAM + ["run", "--policy", str(policy), "--source", "-", "--seconds", "4",
                                      "--sink", os.devnull, "--log", str(shared)],
                             stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: shared.exists() and shared.stat().st_size > 0, 60)
        second = run_process(row, RLBAM + ["run", "--policy", str(policy), "--source", "sim:departure_reentry",
                                           "--lockstep", "--sink", os.devnull, "--log", str(shared)], 120)
        if second is not None and (second.returncode != 2 or b"another live rlbam run" not in second.stderr):
            row.lose(f"a second run on a live run's log: exit {second.returncode}")
        first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    _check_run_log(row, shared, "the first of two runs on one log")
    bar.advance(task)
    # a symlinked lock
    victim = tmp / "victim.txt"
    victim.write_text("precious\n")
    study = tmp / "study"
    study.mkdir()
    (study / ".lock").symlink_to(victim)
    row.tried += 1
    try:
        with study_lock(study):
            pass
        row.lose("a .lock that is a symlink was followed")
    except StudyLockedError:
        pass
    if victim.read_text() != "precious\n":
        row.lose("the target of a symlinked .lock was overwritten")
    bar.advance(task)
    # cleanup through a symlinked folder
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    theirs = elsewhere / ".x.json.abc.part"
    theirs.write_text("live")
    study2 = tmp / "study2"
    study2.mkdir()
    (study2 / "runs").symlink_to(elsewhere, target_is_directory=True)
    row.tried += 1
    remove_stale_parts(study2)
    if not theirs.exists():
        row.lose("stale-part cleanup deleted a file through a symlinked runs/")
    bar.advance(task)
    # a killed train's temp files, then a retrain
    out = tmp / "train"
    (out / "agents").mkdir(parents=True)
    (out / "agents" / ".vql.npz.abc.part").write_bytes(b"half")
    result = cli(row, ["train", "--method", "vql", "--episodes", "5", "--no-evaluate", "--out", str(out)], 300)
    if result is not None and (result.exit_code != 0 or list(out.rglob("*.part"))):
        row.bad(f"train left temp files behind: {[p.name for p in out.rglob('*.part')]} (exit {result.exit_code})")
    bar.advance(task)
    # every decision lost to /dev/full: the logged stats say so
    log = tmp / "full.jsonl"
    result = cli(row, run + ["--sink", "/dev/full", "--log", str(log)], 120)
    if result is not None:
        stats = _check_run_log(row, log, "--sink /dev/full")
        if stats is not None and stats["sink_lost"] != stats["ticks"]:
            row.lose(f"--sink /dev/full: the logged stats say sink_lost {stats['sink_lost']} of {stats['ticks']}")
    bar.advance(task)
    return row


# ----------------------------------------------------------------------------- settings


SETTINGS = [
    ("[study]\nseeds = 5\n", "seeds"), ("[study]\nmethods = 5\n", "methods"), ("[study]\nprotocol = 3\n", "protocol"),
    ("[study]\nseeds = [true, false]\n", "seeds"), ("[study]\nseeds = [0.9, 1.5]\n", "seeds"),
    ('[study]\nseeds = ["012"]\n', "seeds"), ("[study]\nepisodes = -1\n", "episodes"),
    ("[study]\nepisodes = 1e9\n", "episodes"), ("[study]\nmodez = [\"eps\"]\n", "modez"),
    ("[dql]\nnope = 3\n", "nope"), ("[dql]\nbuffer_size = 1000000000000\n", "buffer_size"),
    ("[dql]\nbatch_size = 0\n", "batch_size"), ("[dql]\nhidden = [0, 3]\n", "hidden"),
    ("[dql]\nlearning_rate = nan\n", "learning_rate"), ("[env]\nbogus = 1\n", "bogus"),
    ("[env]\nmix_fraction = 2\n", "mix_fraction"), ("[env]\nt_max = 0\n", "t_max"),
    ("[env]\nsim_frames = 1000000000\n", "sim_frames"), ("[exploration]\ntau = -3\n", "tau"),
    ("[exploration]\ndecay = \"fast\"\n", "decay"), ("[vql]\nalpha = -1\n", "alpha"), ("[mol]\nweights = [1]\n", "weights"),
    ("[trainer]\nx = 1\n", "trainer"),
]
SEEDS = ["1000000", "0-99999999999", "\u0663", "012", "5-2", "0-5000", "x", "-1"]


def area_settings(tmp: Path, bar) -> Row:
    row = Row("study settings checked up front")
    task = bar.add_task("study settings", total=len(SETTINGS) + len(SEEDS))
    for i, (toml, key) in enumerate(SETTINGS):
        path = tmp / f"s{i}.toml"
        path.write_text(toml)
        out = tmp / f"study{i}"
        result = cli(row, ["study", "--scale", "quick", "--config", str(path), "--out", str(out), "--no-report"], 120)
        if cleanly_refused(row, result, f"study TOML {toml.strip()!r}", must_name=key) and out.exists():
            row.bad(f"study TOML {toml.strip()!r}: refused only after {out} was written")
        bar.advance(task)
    for seeds in SEEDS:
        out = tmp / "study-seeds"
        result = cli(row, ["study", "--scale", "quick", "--seeds", seeds, "--out", str(out), "--no-report"], 120)
        if cleanly_refused(row, result, f"--seeds {seeds!r}", must_name="--seeds") and out.exists():
            row.bad(f"--seeds {seeds!r}: refused only after {out} was written")
        bar.advance(task)
    return row


# ----------------------------------------------------------------------------- clock


def area_clock(tmp: Path, bar) -> Row:
    from rlbam.world.perception import NOISE_FREE
    from rlbam.runtime.loop import RuntimeConfig, run
    from rlbam.runtime.sources import ReplaySource, SimulatorSource
    from rlbam.world.simulator import SCENARIOS

    class Sink:
        broken = False

        def __init__(self) -> None:
            self.decisions: list = []

        def write(self, d) -> None:
            self.decisions.append(d)

    class NaNPolicy:
        def q_values(self, obs):
            return np.full(8, np.nan)

    row = Row("time running backwards, invalid Q")
    scales = (0.1, 0.03)  # small weights: small Q-margins, so the dwell rule decides often
    task = bar.add_task("clock", total=len(SCENARIOS) * (len(scales) + 1))
    for scenario in SCENARIOS:
        scenes = SimulatorSource(scenario, 10.0, 0, NOISE_FREE, None).scenes
        n = len(scenes)
        for scale in scales:
            policy = random_policy(scale=scale)
            out, holds = [], []
            for stamps in ([i / 32 for i in range(n)], [10 - i / 32 for i in range(n)]):  # t = 10 - i/32 (binary-exact steps)
                sink = Sink()
                row.tried += 1
                stats = run(policy, ReplaySource([dataclasses.replace(s, t=t) for s, t in zip(scenes, stamps)]), sink,
                            RuntimeConfig(lockstep=True))
                out.append([d.action for d in sink.decisions])
                holds.append(stats.decisions["hold"])
            if out[0] != out[1]:
                row.bad(f"{scenario} (weights x{scale}): stamped backwards it decides otherwise "
                        f"({holds[1]} of {n} holds, {holds[0]} stamped forwards)")
            bar.advance(task)
        sink = Sink()
        row.tried += 1
        run(NaNPolicy(), ReplaySource(scenes), sink, RuntimeConfig(lockstep=True))
        points = {d.look_at for d in sink.decisions if d.source == "invalid_q"}
        if any(d.source == "invalid_q" for d in sink.decisions) and len(points) < 2:
            row.bad(f"{scenario}: the invalid_q fallback looks at one fixed point, it does not scan")
        bar.advance(task)
    return row


def area(name: str, tmp: Path, bar) -> Row:
    return {"models": area_models, "orphans": area_orphans, "stops": area_stops, "outputs": area_outputs,
            "settings": area_settings, "clock": area_clock}[name](tmp, bar)

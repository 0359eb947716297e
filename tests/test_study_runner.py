"""The study runner: resumable, never reuses another config's results, same numbers on Ray."""

import json
import signal
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.study.grid import StudyConfig, build_config, load_toml
from rlbam.study.runner import plan_jobs, run_study
from rlbam.files.run_store import RunStore
from rlbam.files.run_record import RunRecord
from run_records import make_record

TINY = dict(methods=("dql", "vql", "mol"), modes=("eps", "hab"), seeds=(0,), episodes=40, iterations=1, heldout=0)


def comparable(results):
    """Run records (as run_study returns them, or run files' content) without what legitimately
    differs between invocations (timing, hence the hash that covers it)."""
    data = [r.to_dict() if isinstance(r, RunRecord) else r for r in results]
    return {r["hash"]: {k: v for k, v in r.items() if k not in ("timing", "results_hash")} for r in data}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    return out, run_study(StudyConfig(**TINY), out, workers=2)


def test_a_changed_config_gets_new_hashes_and_never_reuses_results(tmp_path):
    a = StudyConfig(**TINY).specs()
    b = StudyConfig(**{**TINY, "exploration": {"tau": 20}}).specs()
    c = StudyConfig(**TINY).specs()
    assert [s.hash for s in a] == [s.hash for s in c]
    hab = [i for i, s in enumerate(a) if s.mode == "hab"]
    assert all(a[i].hash != b[i].hash for i in hab)
    store = RunStore(tmp_path)
    store.write(a[0], make_record("dql", "eps", 0, spec=a[0]))
    assert store.is_done(a[0]) and not store.is_done(StudyConfig(**{**TINY, "episodes": 41}).specs()[0])
    assert store.stale(b) == [store.path(a[0])] or a[0].hash == b[0].hash


def test_jobs_batch_dql_per_worker_and_the_tabular_runs_by_method():
    specs = StudyConfig(**{**TINY, "seeds": (0, 1, 2)}).specs()
    jobs = plan_jobs(specs, 2)
    dql_jobs = [j for j in jobs if j[0].method == "dql"]
    assert len(dql_jobs) == 2 and sum(map(len, dql_jobs)) == 6
    assert [len({s.seed for s in j}) for j in dql_jobs] == [2, 2]  # seeds 0, 1 (+ one of 1) | 1 (the other), 2
    rest = [j for j in jobs if j[0].method != "dql"]
    # one job per method, every seed in it (its runs train in one lockstep)
    assert [(j[0].method, len(j), sorted({s.seed for s in j})) for j in rest] == [("vql", 6, [0, 1, 2]), ("mol", 6, [0, 1, 2])]
    assert all(len({s.method for s in j}) == 1 for j in rest)
    assert sorted(s.name for j in jobs for s in j) == sorted(s.name for s in specs)


def test_the_baselines_scored_in_a_worker_beside_the_runs_are_those_scored_alone(tmp_path):
    from rlbam.files.atomic_io import write_json
    from rlbam.learning.evaluation import baselines
    from rlbam.study.runner import BASELINES_FILE

    config = StudyConfig(**TINY)
    out = tmp_path / "study"
    run_study(config, out, workers=2, baselines=True)  # a worker scores them after the runs' jobs are handed out
    write_json(tmp_path / "alone.json", baselines(iterations=config.iterations, seed=0, heldout=config.heldout,
                                                  draws=config.draws), nonfinite="null")
    beside = (out / BASELINES_FILE).read_bytes()
    assert beside == (tmp_path / "alone.json").read_bytes()
    (out / BASELINES_FILE).unlink()
    seen = []
    run_study(config, out, workers=2, baselines=True, progress=seen.append)  # nothing pending: in this process
    assert seen[-1].skipped == len(config.specs()) and (out / BASELINES_FILE).read_bytes() == beside


def test_a_finished_study_resumes_as_done_and_reports_from_stored_results(reference, tmp_path):
    out, results = reference
    assert len(results) == 6 and {r.method for r in results} == {"dql", "vql", "mol"}
    seen = []
    again = run_study(StudyConfig(**TINY), out, workers=2, progress=seen.append)
    assert seen[-1].skipped == 6 and comparable(again) == comparable(results)
    runner = CliRunner()
    result = runner.invoke(app, ["report", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "report.html").exists() and (out / "report.md").exists()
    assert runner.invoke(app, ["report", str(tmp_path)]).exit_code == 2  # not a study directory


def test_a_study_shares_its_scene_pools_on_disk_and_a_study_reading_them_gives_the_same_numbers(reference, tmp_path):
    import shutil

    from rlbam.study.runner import POOL_CACHE

    out, results = reference
    cached = sorted(p.name for p in (out / POOL_CACHE).glob("*.npz"))
    assert [name.split("-")[:2] for name in cached] == [["sim", "0"]]  # seed 0's training pool, written once
    shutil.copytree(out / POOL_CACHE, tmp_path / POOL_CACHE)  # every worker of this study reads it
    assert comparable(run_study(StudyConfig(**TINY), tmp_path, workers=2)) == comparable(results)


# A fresh process whose simulator cannot build a pool: the report must read the study's pools from
# the study's cache (the runs wrote them there), in its own process and in its forked workers.
REPORT_WITHOUT_SIMULATING = """
import sys
import rlbam.envs.gaze as gaze
from rlbam.study.report import write_report
from rlbam.study.runner import load_study

def no_simulation(*args, **kwargs):
    raise RuntimeError("the report simulated a pool the study had cached")

gaze._simulate_pool = no_simulation
config, _, runs = load_study(sys.argv[1])
write_report(sys.argv[1], runs, None, config.to_dict(), jobs=int(sys.argv[2]))
"""


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_report_reads_the_study_s_training_pools_from_its_pool_cache(reference, tmp_path, jobs):
    import shutil

    out, _ = reference
    study = tmp_path / "study"
    shutil.copytree(out, study)
    done = subprocess.run([sys.executable, "-c", REPORT_WITHOUT_SIMULATING, str(study), str(jobs)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (study / "report.md").exists()
    assert '"pools": 1' in (study / "statistics.json").read_text(encoding="utf-8")  # seed 0's pool, read, not rebuilt


@pytest.mark.blas_equality
def test_ray_backend_gives_identical_results(reference, tmp_path):
    pytest.importorskip("ray")
    _, local = reference
    on_ray = run_study(StudyConfig(**TINY), tmp_path, workers=2, backend="ray")
    assert comparable(on_ray) == comparable(local)


# The driver kills its whole process group (itself and its worker) from its own progress
# callback, right after the first job's runs are stored: a deterministic point mid-study, however
# fast the machine (no kill-timing race).
KILL_AFTER_FIRST_STORE = """
import os, signal, sys
from rlbam.study.grid import StudyConfig
from rlbam.study.runner import run_study

def progress(p):
    if p.skipped < p.done < p.total:
        os.killpg(os.getpgid(0), signal.SIGKILL)

run_study(StudyConfig(**{tiny}), sys.argv[1], workers=1, progress=progress)
"""


@pytest.mark.blas_equality
def test_sigkill_mid_study_then_rerun_gives_every_run_once_with_the_same_numbers(reference, tmp_path):
    """Killed mid-way (workers=1: the DQL runs in lockstep together, the reference's two workers
    trained them apart) and resumed: every run once, each with the uninterrupted study's numbers."""
    _, uninterrupted = reference
    killed = subprocess.run([sys.executable, "-c", KILL_AFTER_FIRST_STORE.format(tiny=repr(TINY)), str(tmp_path)],
                            start_new_session=True, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    runs = tmp_path / "runs"
    assert sorted(p.name.rsplit("-", 1)[0] for p in runs.glob("*.json")) == ["dql-eps-s0-held-out", "dql-hab-s0-held-out"]
    toml = tmp_path.parent / f"{tmp_path.name}.toml"
    toml.write_text("[study]\niterations = 1\nheldout = 0\n")
    cmd = [sys.executable, "-m", "rlbam.cli", "study", "--scale", "quick", "--seeds", "0", "--episodes", "40",
           "--workers", "1", "--no-report", "--out", str(tmp_path), "--config", str(toml)]
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    files = sorted(p.name for p in runs.glob("*.json"))
    assert len(files) == 6 == len(set(f.rsplit("-", 1)[0] for f in files))
    results = [json.loads((runs / f).read_text()) for f in files]
    assert comparable(results) == comparable(uninterrupted)


def test_scales_toml_and_flags_compose(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('[study]\nepisodes = 77\nseeds = [4, 5]\n[exploration]\ntau = 30\n[dql]\nbatch_size = 32\n')
    assert load_toml(toml)["exploration"] == {"tau": 30}
    config = build_config("quick", toml, episodes=88)
    assert config.episodes == 88 and config.seeds == (4, 5) and config.exploration == {"tau": 30}
    assert config.specs()[0].config["train"]["agent"]["batch_size"] == 32
    assert build_config("paper").seeds == tuple(range(9)) and build_config("paper").episodes == 10_000
    with pytest.raises(ValueError, match="methods"):
        build_config("quick", methods=("dql", "sarsa"))
    bad = tmp_path / "bad.toml"
    bad.write_text("[trainer]\nx = 1\n")
    with pytest.raises(ValueError, match="unknown table"):
        load_toml(bad)


def test_the_protocol_is_a_recorded_setting_of_every_run(reference, tmp_path):
    held = StudyConfig(**TINY).specs()
    both = StudyConfig(**{**TINY, "protocol": ("held-out", "seen")}).specs()
    assert len(both) == 2 * len(held)
    by_protocol = {p: [s for s in both if s.protocol == p] for p in ("held-out", "seen")}
    assert [s.hash for s in by_protocol["held-out"]] == [s.hash for s in held]  # adding a protocol reuses runs
    assert not {s.hash for s in held} & {s.hash for s in by_protocol["seen"]}
    assert {s.config["train"]["protocol"] for s in both} == {"held-out", "seen"}
    assert all(s.name.endswith("-" + s.protocol) for s in both)
    out, results = reference
    for r in results:  # every stored run says how it was trained and how it was scored
        assert r.protocol == "held-out" and r.config["train"]["scenes"] == "sim"
        assert r.config["train"]["pool_seed"] == r.seed
        assert r.evaluation.stress["overall"]["episodes"] == 51 and r.training.test_scene_episodes == 0
        assert r.training.stress_in_pool == ["s01-empty-room"]
    with pytest.raises(ValueError, match="protocol: must be a non-empty list of held-out, seen"):
        StudyConfig(**{**TINY, "protocol": ("mix",)})
    toml = tmp_path / "s.toml"
    toml.write_text('[study]\nprotocol = ["held-out", "seen"]\n[mol]\nweights = [1, 0, 0, 0, 0, 0]\n')
    config = build_config("quick", toml)
    assert config.protocol == ("held-out", "seen")
    assert {tuple(s.config["train"]["agent"]["weights"]) for s in config.specs() if s.method == "mol"} == {(1.0, 0, 0, 0, 0, 0)}

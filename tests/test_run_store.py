"""The run record (rlbam-run/2) and the run store that rlbam train --out and rlbam study share."""

from __future__ import annotations

import json

import pytest

from rlbam.files import jsonio
from rlbam.files.run_record import RUN_FORMAT, V1_FORMAT, RecordError, RunRecord, results_hash
from rlbam.files.run_store import RunStore
from rlbam.study.grid import StudyConfig
from rlbam.learning.training import TrainConfig, train_spec
from run_records import make_record, spec_for


def _record(spec=None):
    spec = spec or spec_for("dql", "hab", 0)
    return make_record("dql", "hab", 0, spec=spec, metrics={"first_gaze_accuracy": 0.75, "episodes": 51},
                       stress={"overall": {"first_gaze_accuracy": 0.5}}, generalisation={"first_gaze_accuracy": 0.6},
                       training={"reset_episodes": 3, "epsilons": [1.0, 0.5, 1.0], "steps": [4, 1, 2],
                                 "success": [True, True, False]})


def _as_v1(data: dict) -> dict:
    """A v2 record's content in the layout of an rlbam-run/1 study run file (what main wrote before)."""
    v1_training = ("episodes", "steps_total", "mean_steps", "success_rate", "test_scene_episodes", "stress_in_pool",
                   "reset_episodes", "reset_episodes_test", "reset_episodes_fresh", "total_resets", "epsilons",
                   "thresholds", "steps", "success")
    out = {k: v for k, v in data.items() if k not in ("name", "scoring", "results_hash")}
    out["format"] = V1_FORMAT
    out["training"] = {k: data["training"][k] for k in v1_training}
    out["results_hash"] = results_hash(out)
    return out


def test_a_record_goes_through_the_store_unchanged(tmp_path):
    store, record = RunStore(tmp_path), _record()
    spec = spec_for("dql", "hab", 0)
    path = store.save(spec, record, b"checkpoint")
    assert path == tmp_path / "runs" / f"dql-hab-s0-held-out-{spec.hash}.json"
    assert store.checkpoint_path(spec) == tmp_path / "agents" / f"dql-hab-s0-held-out-{spec.hash}.npz"
    assert store.csv_path(spec).read_text() == record.training.csv() and store.checkpoint_path(spec).read_bytes() == b"checkpoint"
    assert record.training.csv().splitlines()[:2] == ["episode,epsilons,steps,success,first_correct,resets,test_scene,returns",
                                                     "1,1.0,4,1,0,0,0,0.0"]
    assert store.read(spec) == record  # typed: the store hands back RunRecord objects
    data = json.loads(path.read_text())
    assert data["format"] == RUN_FORMAT and path.read_text().count("\n") == 1  # one line, its format first
    assert [k for k in data][:9] == ["format", "name", "hash", "method", "mode", "seed", "protocol", "config", "metrics"]
    assert store.finished() == [(spec, record)] and store.only() == (spec, record)
    other = spec_for("dql", "hab", 1)
    assert store.records([other, spec]) == [record] and store.pending([other, spec]) == [other]


def test_train_and_the_study_name_their_runs_alike():
    study = next(s for s in StudyConfig(seeds=(0,)).specs() if (s.method, s.mode) == ("dql", "hab"))
    alone = train_spec(TrainConfig(method="dql", mode="hab", seed=0))
    assert study.name == alone.name == TrainConfig(method="dql", mode="hab", seed=0).name == "dql-hab-s0-held-out"
    assert study.config["train"] == alone.config["train"] and set(study.config) == set(alone.config)


def test_a_v1_study_run_file_is_read_converted(tmp_path):
    store, spec = RunStore(tmp_path), spec_for("dql", "hab", 0)
    store.write(spec, _record())
    v2 = store.read(spec)
    v1 = _as_v1(jsonio.load(store.path(spec)))
    v1["training"]["wall_time_s"] = 12.5  # some v1 files kept the wall time with the training
    del v1["timing"]
    v1["results_hash"] = results_hash(v1)
    store.path(spec).write_text(jsonio.dumps(v1))
    old = store.read(spec)
    assert old is not None and not store.problems
    assert old.evaluation.metrics == v2.evaluation.metrics and old.evaluation.stress == v2.evaluation.stress
    assert old.evaluation.generalisation == v2.evaluation.generalisation
    for key in ("config", "method", "mode", "seed", "protocol", "name"):
        assert getattr(old, key) == getattr(v2, key), key
    t = old.training  # typed; what v1 did not keep is None, what it implies is counted
    assert (t.reset_episodes, t.epsilons, t.successes) == (3, [1.0, 0.5, 1.0], 2)
    assert t.final_epsilon is None and t.returns is None
    assert old.timing.wall_time_s == 12.5 and old.timing.batched_with == 1


def test_a_damaged_v1_file_is_named_and_counts_as_not_done(tmp_path):
    store, spec = RunStore(tmp_path), spec_for("dql", "hab", 0)
    store.write(spec, _record())
    v1 = _as_v1(jsonio.load(store.path(spec)))
    v1["metrics"]["first_gaze_accuracy"] = 0.99
    store.path(spec).write_text(jsonio.dumps(v1))
    assert store.read(spec) is None and "do not match their hash" in store.problems[store.path(spec)]


def test_a_record_missing_a_field_is_refused_naming_it(tmp_path):
    data = _record().to_dict()
    del data["training"]["reset_episodes_fresh"]
    with pytest.raises(RecordError, match=r"^x\.json: not a run record \(no field training\.reset_episodes_fresh\)"):
        RunRecord.from_dict(data, "x.json")
    store, spec = RunStore(tmp_path), spec_for("dql", "hab", 0)
    data["results_hash"] = results_hash(data)
    store.runs_dir.mkdir()
    store.path(spec).write_text(jsonio.dumps(data))
    assert store.read(spec) is None and "training.reset_episodes_fresh" in store.problems[store.path(spec)]
    assert store.records([spec]) == [] and not store.is_done(spec)


def test_a_record_whose_config_is_not_an_object_is_refused():
    data = {**_record().to_dict(), "config": ["not", "an", "object"]}
    with pytest.raises(RecordError, match=r"^x\.json: not a run record \(config: not an object\)"):
        RunRecord.from_dict(data, "x.json")


def test_a_record_of_another_name_is_not_written(tmp_path):
    with pytest.raises(ValueError, match="is not the record of"):
        RunStore(tmp_path).write(spec_for("dql", "hab", 1), _record())

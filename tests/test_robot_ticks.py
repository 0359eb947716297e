"""A robot's decision log scored as trials (issue 21): a recording in which perception dies midway."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from rlbam import validation as v
from rlbam.cli import app
from rlbam.runtime.core import CoreConfig, DecisionCore
from rlbam.world.saliency import ground_truth
from rlbam.world.scene import TARGETS
from rlbam.world.simulator import simulate

RATE = 30.0


def perception_dies_log(path, seconds: float = 20.0, dies_at: float = 10.0, *, old_truth: bool = False):
    """The ROS node's decision records of a run whose perception stops at ``dies_at``: the EA-argmax
    oracle decides through the shared decision core; after perception stops the node keeps its last
    scene (as /rlbam/world/scene does) and goes stale. The truth is that of the perception actually
    received (null once none is), or with ``old_truth`` the kept scene's (main's bag2jsonl)."""
    scenes = simulate("multiparty", seconds, 3)
    core = DecisionCore(v.OraclePolicy(), CoreConfig())
    lines = []
    last = None
    for k, scene in enumerate(scenes):
        now = k / RATE
        alive = now < dies_at
        if alive:
            last, arrived = scene, now
        age = round(now - arrived, 6)
        decision, _ = core.step(last, clock_s=now, age_s=age, fresh=alive, t=round(now, 6))
        record = decision.to_dict() | {"tick": k + 1, "age_s": age}
        truth = TARGETS[ground_truth(last)] if (alive or old_truth or age <= 0.5) else None
        lines.append(json.dumps(record | {"truth": truth}))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_log_where_perception_dies_midway_is_scored_over_trials(tmp_path):
    path = perception_dies_log(tmp_path / "dies.jsonl")
    read = v.read_trials(path)
    r = read.ticks.to_dict()
    assert r["ticks"] == 600
    stale = r["by_source"]["stale"]
    assert 284 <= stale <= 286  # the second half (300 ticks) after the 0.5 s limit (15 ticks)
    # stale ticks are not scored, and not one is a wrong gaze: they are checked apart
    assert r["scored_ticks"] == r["by_source"].get("policy", 0) + r["by_source"].get("hold", 0)
    c = r["checks"]
    assert c["stale_not_scanning"] == 0 and c["late_decisions"] == 0 and c["onsets_late"] == 0
    assert c["stale_onsets"] == 1
    assert 0.5 < c["onset_age_s"]["min"] <= 0.5 + 1 / RATE + 1e-9
    # ticks grouped into trials: far fewer trials than ticks, each a stretch of one truth
    assert 1 < r["trials"] == len(read.results) < r["scored_ticks"] / 10
    assert all(t.truth in TARGETS for t in read.results)
    # the oracle looks where the EA points, but the dwell rule holds its gaze for a while
    # after the truth moves: tick-level below 100 %, and a trial is right when most of it is
    assert 0.7 < r["tick_accuracy"] < 1.0
    assert r["trial_accuracy"] == sum(t.correct for t in read.results) / len(read.results)
    # the interval over trials is wider than the one that treats ticks as independent
    tick_lo, tick_hi = r["tick_ci_if_independent"]
    trial_lo, trial_hi = r["trial_ci"]
    assert trial_hi - trial_lo > tick_hi - tick_lo


def test_the_old_truth_scored_stale_ticks_as_errors_and_the_new_one_does_not(tmp_path):
    new = v.read_trials(perception_dies_log(tmp_path / "new.jsonl")).ticks.to_dict()
    old = v.read_trials(perception_dies_log(tmp_path / "old.jsonl", old_truth=True)).ticks.to_dict()
    # the stale ticks have no truth now, so they never count; before, their kept-scene truth was a person
    assert new["no_truth"] == 0 and new["scored_ticks"] == old["scored_ticks"]
    naive = sum(1 for line in (tmp_path / "old.jsonl").read_text().splitlines()
                if json.loads(line)["target"] == json.loads(line)["truth"]) / 600
    assert naive < 0.6 < new["tick_accuracy"]


def test_validate_trials_prints_ticks_and_trials_side_by_side(tmp_path):
    path = perception_dies_log(tmp_path / "dies.jsonl")
    out = tmp_path / "val"
    res = CliRunner().invoke(app, ["validate", "--trials", str(path), "--out", str(out)], env={"COLUMNS": "220"})
    assert res.exit_code == 0, res.output
    for text in ("tick-level accuracy", "trial-level accuracy", "stale ticks not scanning", "ticks grouped into"):
        assert text in res.output, text
    data = json.loads((out / "validation.json").read_text())
    assert data["robot_ticks"]["trials"] == data["analysis"]["n"]
    assert "Robot log: ticks and trials" in (out / "report.md").read_text()


def test_stale_checks_catch_a_node_that_keeps_deciding_on_dead_perception(tmp_path):
    lines = []
    for k in range(40):
        age = max(0.0, (k - 10) / RATE)
        lines.append(json.dumps({"t": k / RATE, "target": "person1", "action": 0, "confidence": 0.9, "margin": 3.0,
                                 "oversight": False, "source": "policy", "tick": k, "age_s": age, "truth": "person1"}))
    lines.append(json.dumps({"t": 2.0, "target": "person1", "action": 0, "confidence": None, "margin": None,
                             "oversight": False, "source": "stale", "age_s": 1.0, "truth": None}))
    r = v.read_trials(tmp_path.joinpath("bad.jsonl").write_text("\n".join(lines)) and tmp_path / "bad.jsonl").ticks
    d = r.to_dict()
    assert d["checks"]["late_decisions"] == sum((k - 10) / RATE > 0.5 for k in range(40))
    assert d["checks"]["stale_not_scanning"] == 1 and d["checks"]["onsets_late"] == 1


def test_malformed_lines_are_summarised_and_the_file_is_streamed(tmp_path):
    good = '{"target": "person1", "confidence": 0.9, "margin": 3.1, "truth": "person1"}'
    path = tmp_path / "many.jsonl"
    path.write_text("\n".join([good] * 5 + ["not json"] * 50 + ['{"target": "x"' + " " * 5000 + "}"]) + "\n")
    with pytest.raises(v.TrialsFileError) as err:
        v.read_trials(path, max_line_bytes=1000)
    assert err.value.count == 51 and len(err.value.problems) == v.lab_trials.SHOW_PROBLEMS
    assert "... and 31 more" in str(err.value)
    with pytest.warns(UserWarning) as caught:
        read = v.read_trials(path, skip_malformed=True, max_line_bytes=1000)
    assert len(read.results) == 5 and read.malformed == 51
    assert len(caught) == v.lab_trials.SHOW_PROBLEMS + 1 and "31 more malformed" in str(caught[-1].message)


def test_a_truth_that_flickers_briefly_stays_in_the_trial_around_it(tmp_path):
    def tick(k, truth, target):
        return json.dumps({"t": k / RATE, "target": target, "action": TARGETS.index(target), "confidence": 0.9,
                           "margin": 3.0, "oversight": False, "source": "policy", "tick": k, "truth": truth})

    # person1 for 2 s with a 3-tick flicker to person2 (perception noise), then person2 for 1 s
    truths = ["person1"] * 30 + ["person2"] * 3 + ["person1"] * 30 + ["person2"] * 30
    targets = ["person1"] * 63 + ["person1"] * 10 + ["person2"] * 20  # the dwell rule takes 10 ticks to follow
    path = tmp_path / "flicker.jsonl"
    path.write_text("\n".join(tick(k, t, g) for k, (t, g) in enumerate(zip(truths, targets))) + "\n")
    read = v.read_trials(path)  # min_trial_s 0.5: 15 ticks
    assert [(r.truth, r.target) for r in read.results] == [("person1", "person1"), ("person2", "person2")]
    r = read.ticks.to_dict()
    assert r["scored_ticks"] == 93 and r["scored_correct"] == 30 + 30 + 20
    every = v.read_trials(path, min_trial_s=0)
    assert [(t.truth, t.target) for t in every.results] == [("person1", "person1"), ("person2", "person1"),
                                                             ("person1", "person1"), ("person2", "person2")]

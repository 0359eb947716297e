"""Validation trials that equal a training scene are marked, with accuracy with and without them."""

from __future__ import annotations

import numpy as np

from rlbam.world.observation import OBS_DIM
from rlbam.agents.policy_file import MLPPolicy
from rlbam.reporting.document import render_markdown
from rlbam.validation import ValidationConfig, analyse, draw_trials, run_trials
from rlbam.validation.report import build_report
from rlbam.validation.training_overlap import overlap, training_pool


def test_the_empty_room_trials_are_the_training_pools_scene_and_are_counted_apart(tmp_path):
    config = ValidationConfig()
    trials = draw_trials(config)
    rng = np.random.default_rng(0)
    results = run_trials(MLPPolicy([rng.normal(0, 0.1, (OBS_DIM, 8))], [np.zeros(8)]), trials, config)
    pool, how = training_pool({"run": "dql-hab-3", "scenes": {"source": "sim"}})
    assert "dql-hab-3" in how
    seen = overlap(results, pool, how)
    assert seen["equal"] and seen["equal"] == len(seen["ids"]) < len(results)
    marked = {r.index: r for r in results if r.index in set(seen["ids"])}
    assert all(not r.scene.persons for r in marked.values())  # nobody there: the empty room every pool holds
    rest = [r for r in results if r.index not in marked]
    assert seen["accuracy_without"] == sum(r.correct for r in rest) / len(rest)
    assert seen["accuracy_of_equal"] == sum(r.correct for r in marked.values()) / len(marked)
    analysis = analyse(results)
    analysis["training_overlap"] = seen
    md = render_markdown(build_report(analysis, None, config, tmp_path / "fig8.png"), "v")
    assert f"{seen['equal']} of {len(results)} perceived trial scenes are scenes of the policy's training pool" in md
    assert "without the training scenes" in md
    # a policy without a run record: seed 0's pool, said so; a file-trained one: not rebuilt
    assert "assumed" in training_pool(None)[1]
    assert overlap(results, *training_pool({"scenes": {"source": "file"}}))["equal"] is None

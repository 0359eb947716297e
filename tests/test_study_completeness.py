"""rlbam.study.completeness: stress states in the pools and the test set's tabular-key overlap, in the report."""

from __future__ import annotations

from rlbam.world.data import load_test_states
from rlbam.envs.gaze import GazeEnv, Trial
from rlbam.world.observation import scene_key
from rlbam.reporting.document import Doc, render_markdown
from rlbam.study import completeness
from rlbam.learning.train_config import TrainConfig
from run_records import make_record, spec_for


def runs_of(seeds, methods=("dql", "vql", "mol")):
    def run(m, s):
        spec = spec_for(m, "eps", s, config={"train": TrainConfig(method=m, seed=s, episodes=10).to_dict()})
        return make_record(m, "eps", s, spec=spec, training={"stress_in_pool": ["s01-empty-room"] if s != 1 else []})
    return [run(m, s) for s in seeds for m in methods]


def test_the_key_overlap_counts_test_states_whose_key_a_training_frame_has_per_person_count():
    runs = runs_of([0, 2])
    out = completeness.key_overlap(runs)
    assert out["pools"] == 2  # one pool per seed, shared by the three methods
    states = load_test_states()
    for pool, seed in zip(out["per_pool"], (0, 2)):
        keys = {scene_key(t.base_obs) for t in GazeEnv("sim", sim_seed=seed).trials}
        assert pool["shared"] == sorted(s.id for s in states if scene_key(Trial.of(s.scene).base_obs) in keys)
    assert sum(b["states"] for b in out["by_persons"].values()) == 51
    nobody = out["by_persons"]["nobody"]
    assert nobody["states"] == 7 and nobody["mean"] == 7  # every low-saliency state's key is a training frame's
    assert out["overall"]["mean"] == sum(b["mean"] for b in out["by_persons"].values())
    assert 0 < out["overall"]["mean"] < 51


def test_stress_in_pool_and_the_report_section():
    runs = runs_of([0, 1])
    sp = completeness.stress_in_pool(runs)
    assert sp == {"runs": 6, "states": {"s01-empty-room": 3}}
    doc = Doc()
    completeness.report_section(doc, completeness.completeness(runs), "held-out")
    text = render_markdown(doc, "t")
    assert "s01-empty-room: a training scene in 3 of 6 runs" in text and "Tabular-key overlap" in text

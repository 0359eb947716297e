"""The culture-specific saliency profiles (docs/design.md#culture-specific-profiles): each named
profile valid, documented and selectable by name; the ground-truth differences on hand-built
scenes; the per-profile comparison end to end and its report."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.files import jsonio
from rlbam.cli import app
from rlbam.world.profile_file import profile_digest, profile_of_env, resolve_profile, same_tables
from rlbam.world.saliency import HIGH_CONTACT, LOW_CONTACT, PAPER, PROFILE_NOTES, PROFILES, ground_truth, profile_from_dict
from rlbam.world.scene import Person, Scene
from rlbam.cross_profile.experiment import (
    CrossProfileEnv,
    disagreement,
    load_config,
    pick_examples,
    term_changes,
)

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
CULTURE = ("low-contact", "high-contact")


def _scene(*persons: Person) -> Scene:
    return Scene(persons=tuple(persons))


# A person idle at 1.3 m facing the robot beside one speaking at 2.5 m, also facing.
NEAR_IDLE = _scene(Person(1, 1.3, 0.0, "idle", 0.0), Person(2, 2.5, 0.5, "speaking", 0.0))
# A person idle at 1.0 m beside one speaking at 2.5 m.
ONE_METRE = _scene(Person(1, 1.0, 0.0, "idle", 0.0), Person(2, 2.5, 0.5, "speaking", 0.0))
# Both social: an expression facing the robot against a leaving person turned (theta 60 deg).
FACING = _scene(Person(1, 2.0, 0.0, "expression", 0.0), Person(2, 2.2, 0.8, "leaving", 60.0))
# Nothing changes: one speaking at 2 m, nobody else.
PLAIN = _scene(Person(1, 2.0, 0.0, "speaking", 120.0))


# -- each named profile ---------------------------------------------------------------------
@pytest.mark.parametrize("name", CULTURE)
def test_a_named_profile_is_registered_valid_and_documented(name):
    profile = PROFILES[name]
    assert profile.name == name and resolve_profile(name) is profile
    assert profile_from_dict(json.loads(json.dumps(profile.to_dict()))) == profile  # travels as its data
    assert not same_tables(profile, PAPER)
    assert profile.gcs == PAPER.gcs and profile.proxemics == PAPER.proxemics  # only zones and facing change
    assert name in PROFILE_NOTES
    design = (ROOT / "docs" / "design.md").read_text()
    section = design.split("## Culture-specific profiles", 1)[1].split("\n## ", 1)[0]
    assert f"`{name}`" in section and "Hall" in section and "Watson" in section
    assert name in (ROOT / "README.md").read_text()


def test_the_culture_profiles_move_zones_and_the_facing_term_the_stated_way():
    assert LOW_CONTACT.personal_limit_m > PAPER.personal_limit_m > HIGH_CONTACT.personal_limit_m
    assert LOW_CONTACT.orientation["facing"] < PAPER.orientation["facing"] < HIGH_CONTACT.orientation["facing"]
    for p in (LOW_CONTACT, HIGH_CONTACT):
        assert p.orientation["facing"] >= p.orientation["turned"] >= p.orientation["away"]


def test_a_run_config_keeps_the_named_profiles_tables():
    env = {"profile": LOW_CONTACT.to_dict()}
    assert profile_digest(profile_of_env(env)) == profile_digest(LOW_CONTACT)


# -- ground truths on hand-built scenes -----------------------------------------------------
def test_a_person_at_1_3_m_is_personal_under_low_contact_and_social_under_the_papers():
    assert PAPER.zone(1.3) == "social" and LOW_CONTACT.zone(1.3) == "personal" and HIGH_CONTACT.zone(1.3) == "social"
    assert ground_truth(NEAR_IDLE, PAPER) == 1  # the speaker (social, F 100) outranks the idle person
    assert ground_truth(NEAR_IDLE, LOW_CONTACT) == 0  # the idle person is now close: P 1000
    assert ground_truth(NEAR_IDLE, HIGH_CONTACT) == 1


def test_a_person_at_1_m_is_personal_under_the_papers_and_social_under_high_contact():
    assert ground_truth(ONE_METRE, PAPER) == 0 and ground_truth(ONE_METRE, LOW_CONTACT) == 0
    assert ground_truth(ONE_METRE, HIGH_CONTACT) == 1


def test_a_weaker_facing_term_hands_the_gaze_to_a_stronger_cue():
    # paper: 45 + 100 + 30 = 175 against 55 + 100 + 10 = 165; low-contact: 160 against 165
    assert ground_truth(FACING, PAPER) == 0 and ground_truth(FACING, HIGH_CONTACT) == 0
    assert ground_truth(FACING, LOW_CONTACT) == 1


def test_disagreement_counts_and_names_the_scenes_whose_target_changes():
    sets = {"hand": [("near", NEAR_IDLE), ("metre", ONE_METRE), ("facing", FACING), ("plain", PLAIN)]}
    rows = disagreement([PAPER, LOW_CONTACT, HIGH_CONTACT], sets)["hand"]
    assert rows["paper|low-contact"] == {"a": "paper", "b": "low-contact", "n": 4, "differ": 2, "share": 0.5,
                                         "scenes": ["near", "facing"]}
    assert rows["paper|high-contact"]["scenes"] == ["metre"] and rows["paper|high-contact"]["share"] == 0.25
    assert rows["low-contact|high-contact"]["scenes"] == ["near", "metre", "facing"]


def test_the_changed_terms_are_named_per_person():
    changes = term_changes(NEAR_IDLE, PAPER, LOW_CONTACT)
    assert changes[0].startswith("P1 (idle, 1.30 m") and "social -> personal zone, P 100 -> 1000" in changes[0]
    assert "O 30 -> 15" in changes[0]
    assert term_changes(PLAIN, PAPER, HIGH_CONTACT) == []  # 2 m, turned away: the same terms


def test_examples_are_scenes_whose_ground_truth_differs_taken_from_each_pair_in_turn():
    sets = {"hand": [("near", NEAR_IDLE), ("metre", ONE_METRE), ("facing", FACING), ("plain", PLAIN)]}
    examples = pick_examples([PAPER, LOW_CONTACT, HIGH_CONTACT], sets, 3)
    assert [(e["scene"], e["a"], e["b"]) for e in examples] == [
        ("near", "paper", "low-contact"), ("metre", "paper", "high-contact"), ("facing", "low-contact", "high-contact")]
    assert examples[0]["target_a"] == "person2" and examples[0]["target_b"] == "person1"


def test_a_policy_scored_under_another_profile_sees_its_own_encoding():
    from rlbam.world.observation import encode_scene

    env = CrossProfileEnv([NEAR_IDLE], observe=PAPER, profile=LOW_CONTACT)
    obs, _ = env.reset(seed=0, options={"index": 0})
    assert env.goal == 0  # the goal is low-contact's
    base = encode_scene(NEAR_IDLE, PAPER)
    assert np.array_equal(obs[: len(base) - 8], base[: len(base) - 8])  # the scene part as the paper encodes it
    with pytest.raises(ValueError, match="options.scene"):
        env.reset(options={"scene": PLAIN})


# -- selectable by name on the command line ---------------------------------------------------
def test_saliency_takes_a_named_culture_profile(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(NEAR_IDLE.to_json())
    targets = {}
    for name in ("paper", "low-contact"):
        result = runner.invoke(app, ["saliency", str(path), "--json", "--profile", name])
        assert result.exit_code == 0, result.output
        targets[name] = json.loads(result.output)["target"]
    assert targets == {"paper": "person2", "low-contact": "person1"}
    result = runner.invoke(app, ["saliency", str(path), "--profile", "mid-contact"])
    assert result.exit_code != 0 and "mid-contact" in result.output and "low-contact" in result.output


def test_train_and_evaluate_take_a_named_culture_profile(tmp_path):
    run_dir = tmp_path / "run"
    result = runner.invoke(app, ["train", "--episodes", "30", "--mode", "hab", "--profile", "high-contact",
                                 "--no-evaluate", "--out", str(run_dir)])
    assert result.exit_code == 0, result.output
    from rlbam.learning.training import load_record

    assert same_tables(profile_of_env(load_record(run_dir).config["train"]["env"]), HIGH_CONTACT)
    result = runner.invoke(app, ["evaluate", str(run_dir), "--iterations", "1", "--heldout", "0", "--no-stress",
                                 "--profile", "high-contact", "--out", str(tmp_path / "e.json")])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "e.json").read_text())["profile"] == "high-contact"
    refused = runner.invoke(app, ["evaluate", str(run_dir), "--iterations", "1", "--heldout", "0", "--no-stress",
                                  "--profile", "low-contact"])
    assert refused.exit_code != 0 and "--profile" in refused.output


# -- the comparison's config ------------------------------------------------------------------
def test_the_example_study_config_loads():
    config = load_config(ROOT / "examples" / "profiles_study.toml")
    assert [p.name for p in config.resolved()] == ["paper", "low-contact", "high-contact"]
    study = config.study_config(LOW_CONTACT)
    assert study.methods == ("dql",) and same_tables(profile_of_env(study.env), LOW_CONTACT)
    assert config.study_config(PAPER).env.get("profile") is None  # the paper's runs hash as a plain study's


def test_a_profile_file_beside_the_config_takes_part_under_its_name(tmp_path):
    (tmp_path / "lab.toml").write_text('name = "lab"\npersonal_limit_m = 0.8\n')
    path = tmp_path / "cmp.toml"
    path.write_text('[profiles]\nnames = ["paper", "lab.toml"]\n[study]\nseeds = [4]\nepisodes = 50\n')
    config = load_config(path, episodes=60)
    lab = config.resolved()[1]
    assert lab.name == "lab" and lab.personal_limit_m == 0.8
    assert config.seeds == (4,) and config.episodes == 60  # the flag wins over the file
    assert config.study_config(lab).env["profile"]["personal_limit_m"] == 0.8


@pytest.mark.parametrize("text, named", [
    ('[study]\nmethods = ["vql"]\n', "study.methods"),
    ('[profiles]\nnames = ["paper", "mid-contact"]\n', "mid-contact"),
    ('[profiles]\nnames = ["paper"]\n', "profiles"),
    ('[env]\nprofile = "paper"\n', "env.profile"),
    ('[grid]\n', "[grid]"),
    ('[study]\nmodes = ["greedy"]\n', "modes"),
])
def test_a_bad_study_config_is_refused_naming_the_setting(tmp_path, text, named):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(named)):
        load_config(path)


# -- end to end ---------------------------------------------------------------------------------
def test_the_comparison_runs_end_to_end_and_reports_the_differences(tmp_path):
    out = tmp_path / "cmp"
    args = ["profiles", "--seeds", "0", "--episodes", "30", "--iterations", "1", "--heldout", "12",
            "--scenario-scenes", "20", "--examples", "2", "--workers", "1", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = jsonio.load(out / "profiles.json")
    names = ["paper", "low-contact", "high-contact"]
    assert list(data["profiles"]) == names
    # the disagreement rates are the hand count over the 51 test states
    from rlbam.world.data import load_test_states

    states = load_test_states(name="test")
    differ = [s.id for s in states if ground_truth(s.scene, PAPER) != ground_truth(s.scene, HIGH_CONTACT)]
    entry = data["disagreement"]["test"]["paper|high-contact"]
    assert entry["scenes"] == differ and entry["share"] == len(differ) / 51 and differ
    assert set(data["sets"]) >= {"test", "stress", "scenario:multiparty"}
    # the diagonal of the cross matrix is each study's own stored score
    for name in names:
        run = jsonio.load(next((out / name / "runs").glob("*.json")))
        own = data["matrix"]["hab"]["test.first_gaze_accuracy"][name][name]
        assert own["n"] == 1 and own["mean"] == run["metrics"]["first_gaze_accuracy"]
        assert data["matrix"]["hab"]["fresh.first_gaze_accuracy"][name][name]["mean"] == \
            run["generalisation"]["first_gaze_accuracy"]
    assert len(data["runs"]) == 9
    # the policies' disagreement is counted from their first choices, seed for seed
    own = {r["trained"]: r for r in data["runs"] if r["trained"] == r["scored"]}
    ca, cb = own["paper"]["test"]["first_choices"], own["high-contact"]["test"]["first_choices"]
    assert len(ca) == 51
    share = sum(x != y for x, y in zip(ca, cb)) / 51
    assert data["policy_disagreement"]["hab"]["paper|high-contact"]["test"]["mean"] == share
    assert data["policy_disagreement"]["hab"]["paper|paper"]["test"]["n"] == 0  # one seed: no pair of seeds
    assert "policies differ" in (out / "report.md").read_text()
    # the report lists the differences and embeds one PNG per example
    md = (out / "report.md").read_text()
    assert "paper vs high-contact" in md and ", ".join(differ) in md
    assert f"{100 * len(differ) / 51:.1f} % ({len(differ)})" in md
    html = (out / "report.html").read_text()
    assert len(data["examples"]) == 2
    assert html.count("data:image/png;base64,") == 2 and "src=\"examples/" not in html
    for ex in data["examples"]:
        assert (out / ex["png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert ex["target_a"] != ex["target_b"]
    # the same command resumes: nothing is retrained
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/runs/*.json")}
    again = runner.invoke(app, args)
    assert again.exit_code == 0, again.output
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/runs/*.json")} == stamps

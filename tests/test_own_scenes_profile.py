"""A lab's own scenes and saliency profile: loading, the split, training on them, and the
profile travelling from the run config into the exported policy and the runtime."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.envs import GazeEnv
from rlbam.agents.policy_file import MLPPolicy
from rlbam.world.profile_file import (
    check_profile,
    env_settings,
    load_profile_toml,
    profile_of,
    same_tables,
)
from rlbam.world.saliency import PAPER, ground_truth, profile_from_dict
from rlbam.world.scene import Person, Scene, write_jsonl
from rlbam.world.user_scenes import SceneFileError, load_part, load_scene_file, scene_file_spec, split_indices

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
LAB_TOML = 'name = "lab"\npersonal_limit_m = 0.8\n[gcs]\nspeaking = 120\n[proxemics]\npersonal = 300\n'


def streams(n: int, seconds: float = 3.0, first_seed: int = 11) -> list[Scene]:
    """A lab's recording: ``n`` 30 Hz streams of the paper's scenarios, one after the other."""
    from rlbam.world.simulator import SCENARIOS, simulate

    names = list(SCENARIOS)
    return [f for k in range(n) for f in simulate(names[k % len(names)], seconds, seed=first_seed + k)]


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenes") / "lab.jsonl"
    write_jsonl(streams(10), path)
    return path


@pytest.fixture(scope="module")
def lab_toml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("profile") / "lab.toml"
    path.write_text(LAB_TOML)
    return path


# -- the profile ---------------------------------------------------------------------------
def test_the_example_profile_file_is_the_papers_tables():
    profile = load_profile_toml(ROOT / "examples" / "profile.toml")
    assert same_tables(profile, PAPER)
    assert profile.to_dict() == PAPER.to_dict()


def test_a_profile_file_sets_what_it_names_and_keeps_the_papers_rest(lab_toml):
    profile = load_profile_toml(lab_toml)
    assert profile.name == "lab" and profile.gcs["speaking"] == 120 and profile.gcs["gesturing"] == 65
    assert profile.proxemics["personal"] == 300 and profile.personal_limit_m == 0.8
    assert profile_from_dict(json.loads(json.dumps(profile.to_dict()))) == profile  # JSON round trip


@pytest.mark.parametrize("text, named", [
    ("[gcs]\nspeking = 1\n", "gcs.speking"),
    ("[gcs]\nspeaking = 'loud'\n", "gcs.speaking"),
    ("[proxemics]\npersonal = nan\n", "proxemics.personal"),
    ("colour = 3\n", "colour"),
    ("personal_limit_m = 5.0\n", "personal_limit_m < social_limit_m"),
    ("priority = ['speaking', 'juggling']\n", "priority"),
    ("eam_decay = 1.5\n", "eam_decay"),
    ("[gcs\n", "not valid TOML"),
])
def test_a_bad_profile_file_is_refused_naming_the_key(tmp_path, text, named):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"bad\.toml") as err:
        load_profile_toml(path)
    assert named in str(err.value)


def test_another_profile_is_refused_unless_allowed(lab_toml):
    lab = load_profile_toml(lab_toml)
    assert check_profile(lab, None, False) is lab
    with pytest.raises(ValueError, match="--allow-profile-mismatch"):
        check_profile(lab, PAPER, False)
    assert check_profile(lab, PAPER, True) is PAPER


# -- the scene file ------------------------------------------------------------------------
def test_a_scene_file_is_refused_with_every_bad_line_numbered(tmp_path):
    good = Scene((Person(1, 1.0, 0.0, "speaking"),)).to_json()
    bad = json.loads(good)
    bad["persons"][0]["activity"] = "juggling"
    path = tmp_path / "scenes.jsonl"
    path.write_text("\n".join([good, json.dumps(bad), "", good, "{not json"]) + "\n")
    with pytest.raises(SceneFileError) as err:
        load_scene_file(path)
    message = str(err.value)
    assert "2 bad line(s)" in message and "line 2: persons[0].activity" in message and "line 5" in message


def test_the_split_is_by_group_seeded_and_stable(scene_file, tmp_path):
    from rlbam.world.user_scenes import group_keys

    loaded = load_scene_file(scene_file)
    scenes = loaded.scenes
    train, test = split_indices(scenes, groups=loaded.groups)
    assert sorted(train + test) == list(range(len(scenes))) and train and test
    keys = group_keys(scenes, loaded.groups)
    assert len(set(keys)) == 10  # one group per 30 Hz stream (each starts again at t = 0)
    sides = {}
    for i in train:
        sides.setdefault(keys[i], set()).add("train")
    for i in test:
        sides.setdefault(keys[i], set()).add("test")
    assert all(len(v) == 1 for v in sides.values())  # whole streams go to one side
    assert split_indices(scenes, groups=loaded.groups) == (train, test)
    assert split_indices(scenes, split_seed=1, groups=loaded.groups) != (train, test)
    # another stream recorded later moves none of the earlier frames
    more = list(scenes) + streams(1, first_seed=99)
    train2, test2 = split_indices(more, groups=[None] * len(more))
    assert [i for i in train2 if i < len(scenes)] == train and [i for i in test2 if i < len(scenes)] == test
    # a `group` per line: lines of one visit stay together however far apart in time
    path = tmp_path / "grouped.jsonl"
    lines = [json.dumps({**json.loads(s.to_json()), "group": f"visit-{i % 2}"}) for i, s in enumerate(scenes[:200])]
    path.write_text("\n".join(lines) + "\n")
    grouped = load_scene_file(path)
    assert set(grouped.groups) == {"visit-0", "visit-1"}
    a, b = split_indices(grouped.scenes, test_fraction=0.5, groups=grouped.groups)
    owners: dict = {}
    for sc, g in zip(grouped.scenes, grouped.groups):
        owners.setdefault(sc.content, set()).add(g)
    own = {i for i, sc in enumerate(grouped.scenes) if len(owners[sc.content]) == 1}  # the rest go by content
    assert own and {grouped.groups[i] for i in a if i in own}.isdisjoint({grouped.groups[i] for i in b if i in own})
    assert not {grouped.scenes[i].content for i in a} & {grouped.scenes[i].content for i in b}
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps({**json.loads(scenes[0].to_json()), "group": True}) + "\n")
    with pytest.raises(SceneFileError, match="line 1: group"):
        load_scene_file(bad)


def test_no_test_frame_of_30_hz_streams_sees_what_a_training_frame_sees(scene_file):
    """The frame-by-frame split put the training frames, nudged, into the test part; by group, none."""
    from rlbam.world.observation import encode_scene
    from rlbam.world.user_scenes import OBS_TOLERANCE, check_file_held_out, near_observations

    loaded = load_scene_file(scene_file)
    obs = np.array([encode_scene(s) for s in loaded.scenes])
    train, test = split_indices(loaded.scenes, groups=loaded.groups)
    assert near_observations(obs[train], obs[test], OBS_TOLERANCE) == []
    assert not {loaded.scenes[i].content for i in train} & {loaded.scenes[i].content for i in test}
    # the earlier split, frame by frame, on the same file: many test frames are a training frame nudged
    old_train, old_test = split_indices(loaded.scenes)
    assert len(near_observations(obs[old_train], obs[old_test], OBS_TOLERANCE)) > 0.1 * len(old_test)
    spec = scene_file_spec(scene_file)
    check_file_held_out(spec)  # the env's check passes on the group split ...
    with pytest.raises(SceneFileError, match="within 0.01 in every observation value"):
        check_file_held_out({k: v for k, v in spec.items() if k != "split"})  # ... and names the frame split's leak


def test_a_run_config_pins_the_file_content(tmp_path, scene_file):
    copy = tmp_path / "copy.jsonl"
    copy.write_bytes(scene_file.read_bytes())
    spec = scene_file_spec(copy)
    assert spec["split"] == "group" and spec["group_gap_s"] == 1.0
    assert len(load_part(spec, "train")) + len(load_part(spec, "test")) == len(load_scene_file(copy).scenes)
    copy.write_text(copy.read_text().splitlines()[0] + "\n" + copy.read_text())
    with pytest.raises(SceneFileError, match="has changed since"):
        load_part(spec, "train")


def test_the_env_draws_the_train_part_labelled_under_the_profile(scene_file, lab_toml):
    lab = load_profile_toml(lab_toml)
    spec = scene_file_spec(scene_file)
    env = GazeEnv("file", scene_file=spec, profile=lab.to_dict())
    train = load_part(spec, "train")
    assert [t.scene for t in env.trials] == train
    assert [t.goal for t in env.trials] == [ground_truth(s, lab) for s in train]
    assert {t.source for t in env.trials} == {"file"}
    with pytest.raises(ValueError, match="scene_file"):
        GazeEnv("sim", scene_file=spec)


# -- end to end through the command line ---------------------------------------------------
def test_train_evaluate_export_run_with_own_scenes_and_profile(tmp_path, scene_file, lab_toml):
    run_dir = tmp_path / "run"
    result = runner.invoke(app, ["train", "--episodes", "400", "--scenes", str(scene_file), "--profile", str(lab_toml),
                                 "--out", str(run_dir)])
    assert result.exit_code == 0, result.output
    from rlbam.files.run_store import RunStore

    store = RunStore(run_dir)
    spec, record = store.only()
    train_config = record.config["train"]
    assert train_config["scenes"] == "file"
    assert train_config["env"]["scene_file"]["sha256"] == load_scene_file(scene_file).sha256
    assert train_config["env"]["profile"]["name"] == "lab"
    n_test = len(load_part(train_config["env"]["scene_file"], "test"))
    assert record.evaluation.metrics["episodes"] == 20 * n_test and record.evaluation.scoring["profile"] == "lab"
    csv = store.csv_path(spec).read_text().splitlines()
    assert csv[0].startswith("episode,epsilons,steps,success,first_correct") and len(csv) == 401

    policy_path = tmp_path / "policy.npz"
    result = runner.invoke(app, ["export", str(run_dir), "--out", str(policy_path)])
    assert result.exit_code == 0, result.output
    policy = MLPPolicy.load(policy_path)
    assert same_tables(profile_of(policy), load_profile_toml(lab_toml))
    assert policy.meta["scenes"]["sha256"] == train_config["env"]["scene_file"]["sha256"]

    result = runner.invoke(app, ["evaluate", str(policy_path), "--scenes", str(scene_file), "--heldout", "0",
                                 "--iterations", "2", "--out", str(tmp_path / "e.json")])
    assert result.exit_code == 0, result.output
    scored = json.loads((tmp_path / "e.json").read_text())
    assert scored["overall"]["episodes"] == 2 * n_test and scored["profile"] == "lab"

    stream = tmp_path / "stream.jsonl"
    write_jsonl(load_part(train_config["env"]["scene_file"], "test"), stream)
    sink = tmp_path / "decisions.jsonl"
    result = runner.invoke(app, ["run", "--policy", str(policy_path), "--source", str(stream), "--lockstep",
                                 "--sink", str(sink)])
    assert result.exit_code == 0, result.output
    assert len(sink.read_text().splitlines()) == n_test
    refused = runner.invoke(app, ["run", "--policy", str(policy_path), "--source", str(stream), "--lockstep",
                                  "--profile", "paper"])
    assert refused.exit_code == 2 and "--allow-profile-mismatch" in refused.output


def test_the_runtime_encodes_with_the_policys_profile(lab_toml):
    """Same weights, other tables: the runtime's observation (hence Q) follows the policy's profile."""
    from rlbam.world.observation import OBS_DIM
    from rlbam.runtime.loop import RuntimeConfig, run

    lab = load_profile_toml(lab_toml)
    rng = np.random.default_rng(0)
    weights = [rng.normal(size=(OBS_DIM, 8))]
    scene = Scene((Person(1, 1.0, 0.0, "speaking"),))  # 1.0 m: personal for the paper, social for the lab

    class One:
        def frames(self):
            yield scene

        def close(self):
            pass

    class Keep:
        def __init__(self):
            self.out = []

        def write(self, d):
            self.out.append(d)

        def close(self):
            pass

    q = {}
    for name, prof in (("paper", PAPER), ("lab", lab)):
        policy = MLPPolicy(weights, [np.zeros(8)], meta=env_settings(prof))
        sink = Keep()
        run(policy, One(), sink, RuntimeConfig(lockstep=True))
        q[name] = sink.out[0].margin
    assert q["paper"] != q["lab"]


def test_a_study_with_own_scenes_and_profile_records_them_and_exports_them(tmp_path, scene_file, lab_toml):
    out = tmp_path / "study"
    result = runner.invoke(app, ["study", "--scale", "quick", "--methods", "dql", "--modes", "eps", "--seeds", "0",
                                 "--episodes", "60", "--scenes", str(scene_file), "--profile", str(lab_toml),
                                 "--out", str(out), "--workers", "1", "--no-report"])
    assert result.exit_code == 0, result.output
    (run_file,) = (out / "runs").glob("*.json")
    stored = json.loads(run_file.read_text())
    env = stored["config"]["train"]["env"]
    assert env["scene_file"]["sha256"] == load_scene_file(scene_file).sha256 and env["profile"]["name"] == "lab"
    assert run_file.with_suffix(".csv").is_file()
    assert json.loads((out / "baselines.json").read_text())["policies"]["rule-based"]["profile"] == "lab"
    # another scene file gives other run hashes: nothing made from other scenes is reused
    other = tmp_path / "other.jsonl"
    other.write_text("\n".join(scene_file.read_text().splitlines()[:-1]) + "\n")
    from rlbam.study.grid import build_config
    from rlbam.world.user_scenes import scene_file_spec as spec_of

    hashes = []
    for f in (scene_file, other):
        config = build_config("quick", methods=("dql",), modes=("eps",), seeds=(0,), episodes=60)
        config.scenes, config.env = "file", {"scene_file": spec_of(f), **env_settings(load_profile_toml(lab_toml))}
        hashes.append(config.specs()[0].hash)
    assert hashes[0] == run_file.stem.rsplit("-", 1)[1] and hashes[0] != hashes[1]
    # the study's agent exports with the study's profile
    (agent,) = (out / "agents").glob("*.npz")
    result = runner.invoke(app, ["export", str(agent), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code == 0, result.output
    assert profile_of(MLPPolicy.load(tmp_path / "p.npz")).name == "lab"


def test_ros_and_validate_refuse_another_profile_unless_told(tmp_path, lab_toml):
    from rlbam.world.observation import OBS_DIM

    lab = load_profile_toml(lab_toml)
    path = tmp_path / "lab_policy.npz"
    MLPPolicy([np.zeros((OBS_DIM, 8))], [np.zeros(8)], meta=env_settings(lab)).save(path)
    for command in (["ros", "--policy", str(path), "--profile", "paper"],
                    ["validate", "--policy", str(path), "--profile", "paper", "--no-gap"]):
        result = runner.invoke(app, command)
        assert result.exit_code == 2 and "--allow-profile-mismatch" in " ".join(result.output.split()), command
    # told to: the node is handed a copy of the policy that carries the given profile
    result = runner.invoke(app, ["ros", "--policy", str(path), "--profile", "paper", "--allow-profile-mismatch"])
    assert "running with " in result.output
    copy = Path(result.output.split("running with ", 1)[1].split(":", 1)[0])
    assert same_tables(profile_of(MLPPolicy.load(copy)), PAPER)


def test_a_profile_object_or_file_in_python_travels_as_its_data(lab_toml):
    from rlbam.world.saliency import SaliencyProfile
    from rlbam.learning.training import TrainConfig, train

    lab = load_profile_toml(lab_toml)
    for given in (lab, str(lab_toml), lab.to_dict()):
        config = TrainConfig(episodes=5, env={"profile": given})
        assert config.to_dict()["env"]["profile"] == json.loads(json.dumps(lab.to_dict()))
    assert "profile" not in TrainConfig(env={"profile": SaliencyProfile()}).env  # the paper's adds nothing
    assert train(TrainConfig(episodes=5, env={"profile": lab})).training.episodes == 5
    with pytest.raises(ValueError, match=r"env\.profile\.gcs\.speking"):
        TrainConfig(env={"profile": {"gcs": {"speking": 1}}})


def test_the_set_network_refuses_own_scenes_and_profile_by_name(tmp_path, scene_file, lab_toml):
    for extra, option in ((["--scenes", str(scene_file)], "--scenes"), (["--profile", str(lab_toml)], "--profile")):
        result = runner.invoke(app, ["train", "--method", "set", "--episodes", "5", "--out", str(tmp_path / "r"), *extra])
        assert result.exit_code == 2 and result.output.startswith(f"error: {option}:"), result.output


def test_validate_draws_and_scores_under_the_policys_own_profile(tmp_path, lab_toml):
    """No --profile: the trials' ground truth is the EA argmax under the profile in the file."""
    from rlbam.world.observation import OBS_DIM
    from rlbam.world.scene import TARGETS
    from rlbam.validation import ValidationConfig, draw_trials

    lab = load_profile_toml(lab_toml)
    path = tmp_path / "lab_policy.npz"
    MLPPolicy([np.zeros((OBS_DIM, 8))], [np.zeros(8)], meta=env_settings(lab)).save(path)
    result = runner.invoke(app, ["validate", "--policy", str(path), "--no-gap", "--out", str(tmp_path / "v")])
    assert result.exit_code == 0, result.output
    assert "profile lab" in result.output
    truths = [json.loads(line)["truth"] for line in (tmp_path / "v" / "trials.jsonl").read_text().splitlines()]
    assert truths == [t.truth_target for t in draw_trials(ValidationConfig(), profile=lab)]
    assert truths != [TARGETS[t.truth] for t in draw_trials(ValidationConfig(), profile=PAPER)]


def test_the_ros_node_tracks_and_decides_under_the_policys_own_profile(lab_toml):
    """The node's scene tracker (EAM decay, scoring) and decision core (encoding) take the
    profile stored in the policy file, as rlbam run does."""
    from rlbam.world.observation import OBS_DIM
    from rlbam.runtime.ros.bridge import build_parser, node_parts, resolve_options

    lab = load_profile_toml(lab_toml)
    options = resolve_options(build_parser().parse_args(["--policy", "p"]))
    for profile in (lab, PAPER):
        policy = MLPPolicy([np.zeros((OBS_DIM, 8))], [np.zeros(8)], meta=env_settings(profile))
        tracker, core = node_parts(policy, options)
        assert same_tables(tracker.profile, profile) and same_tables(core.decider.profile, profile)

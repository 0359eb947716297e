"""A Stable-Baselines3 DQN trained on held-out scenes, exported for the robot, scored on what it never saw.

    python examples/sb3_heldout.py --scenes examples/lab_scenes.jsonl \
        --profile examples/lab_profile.toml --steps 50000 --out sb3-lab

With ``--scenes FILE`` the DQN trains on the file's train part and is scored on its held-out test
part (whole streams, split by their ``group``: docs/design.md#own-scenes); without it, on the
simulator's held-out pool (``gym.make("rlbam/Gaze-v0")``'s default: no test or stress state) and
scored on the 51 test states. Not on ``scenes="mix"``: that mix holds the 51 test states
themselves, which ``rlbam evaluate`` then scores. The export (``rlbam export --from-sb3``) is the
policy file the robot runs with numpy alone (``rlbam run --policy``, ``rlbam ros``).
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import gymnasium as gym

import rlbam  # noqa: F401  (registers rlbam/Gaze-v0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=Path, help="a scene file (JSON lines, e.g. from rlbam scenes or bag2jsonl)")
    parser.add_argument("--profile", default="paper", help="paper, a named profile or a profile .toml")
    parser.add_argument("--steps", type=int, default=50_000, help="SB3 training steps (default 50,000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("sb3-run"), help="directory for the model and the policy")
    args = parser.parse_args()

    from stable_baselines3 import DQN

    from rlbam.agents.policy_file import load_policy
    from rlbam.envs.gaze import GazeEnv
    from rlbam.learning.episode_runner import run_episodes, scene_labels
    from rlbam.learning.evaluation import episode_rates
    from rlbam.world.profile_file import resolve_profile
    from rlbam.world.user_scenes import load_part, scene_file_spec

    profile = resolve_profile(args.profile)
    if args.scenes is not None:
        spec = scene_file_spec(args.scenes)  # the file's held-out split, as rlbam train --scenes makes it
        env = gym.make("rlbam/Gaze-v0", scenes="file", scene_file=spec, profile=profile)
        scored = GazeEnv(scenes=load_part(spec, "test"), profile=profile)
        what = f"the held-out test part of {args.scenes.name}"
    else:
        env = gym.make("rlbam/Gaze-v0", profile=profile)  # held out from the test and stress states
        scored = GazeEnv(scenes="test", profile=profile)
        what = "the 51 test states"
    args.out.mkdir(parents=True, exist_ok=True)
    model = DQN("MlpPolicy", env, learning_starts=min(1000, args.steps // 2), seed=args.seed, verbose=0)
    model.learn(args.steps)
    zip_path, policy_path = args.out / "sb3_dqn.zip", args.out / "sb3_policy.npz"
    model.save(zip_path)
    profile_args = [] if args.profile == "paper" else ["--profile", str(args.profile)]
    subprocess.run(["rlbam", "export", "--from-sb3", str(zip_path), "--out", str(policy_path), *profile_args],
                   check=True)
    episodes = run_episodes(load_policy(policy_path), scored, scene_labels(scored), passes=5, seed=args.seed)
    rates = episode_rates(episodes)
    print(f"{policy_path}: on {what} ({rates['episodes']} greedy episodes): first-gaze accuracy "
          f"{rates['first_gaze_accuracy']:.1%}, success {rates['success_rate']:.1%}, avg steps {rates['avg_steps']:.2f}")


if __name__ == "__main__":
    main()

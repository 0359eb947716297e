#!/usr/bin/env bash
# From a lab's scenes to a gaze policy on the robot (docs/own-data.md), in four commands:
# build the scene set, train on its train part (its held-out test part scored), export the
# policy for the robot, and replay the scenes through the runtime.
#
#   examples/lab_to_policy.sh                 # the paper's 10,000 episodes: a few minutes
#   EPISODES=300 OUT=/tmp/lab examples/lab_to_policy.sh
#
# Settings (environment): OUT (default lab-run), COUNT scenes (500), EPISODES (10000), SEED (0),
# PROFILE (examples/lab_profile.toml), SCENES (a scene file of your own, e.g. from
# `rlbam bag2jsonl`: then no scene set is built).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${OUT:-lab-run}
profile=${PROFILE:-$here/lab_profile.toml}
seed=${SEED:-0}
mkdir -p "$out"

# 1. The scene set: the paper's six scenarios, frames 1 s apart, a `group` per stream
#    (examples/lab_scenes.jsonl was made so, with --count 200).
scenes=${SCENES:-$out/lab_scenes.jsonl}
if [ -z "${SCENES:-}" ]; then
  rlbam scenes --count "${COUNT:-500}" --profile "$profile" --out "$scenes"
fi

# 2. Train DQL with habituation on the file's train part; its held-out test part (whole
#    streams, split by group) is what the run is scored on.
rlbam train --method dql --mode hab --seed "$seed" --episodes "${EPISODES:-10000}" \
  --scenes "$scenes" --profile "$profile" --out "$out/store"

# 3. The robot's policy file: the network and the profile it was trained with, numpy only.
rlbam export "$out/store" --out "$out/policy.npz"

# 4. Replay the scenes through the 30 Hz runtime, one decision per frame.
rlbam run --policy "$out/policy.npz" --source "$scenes" --lockstep --sink "$out/decisions.jsonl"
echo "policy: $out/policy.npz; decisions: $out/decisions.jsonl"

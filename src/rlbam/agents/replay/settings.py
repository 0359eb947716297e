"""The settings every replay learner shares (DQL, the set network), checked one way."""

from __future__ import annotations

from typing import Any

from rlbam.files.checks import check_int, check_number


def check_replay_settings(config: Any) -> None:
    """Check (and convert) the settings DQL and the set network share: learning rate, gamma, the
    Huber delta, the target refresh, the replay buffer, the batch, warm-up, update cadence, seed."""
    for name, lo in (("target_every_episodes", 1), ("buffer_size", 1), ("batch_size", 1),
                     ("warmup_steps", 1), ("train_every", 1), ("seed", 0)):
        setattr(config, name, int(check_int(name, getattr(config, name), lo=lo, numpy=True)))
    config.learning_rate = float(check_number("learning_rate", config.learning_rate, lo=0.0, lo_open=True, finite=True,
                                              numpy=True))
    config.gamma = float(check_number("gamma", config.gamma, lo=0.0, hi=1.0, finite=True, numpy=True))
    config.huber_delta = float(check_number("huber_delta", config.huber_delta, lo=0.0, lo_open=True, finite=True,
                                            numpy=True))


__all__ = ["check_replay_settings"]

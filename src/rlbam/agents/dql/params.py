"""DQL's network parameters in the canonical layout (numpy, ``W`` as [in, out]), the one both
DQL backends and every checkpoint use (docs/design.md#checkpoints): their names, their shapes
and the initial weights of a seed (the torch moves are :mod:`rlbam.agents.replay.torch_state`'s).
"""

from __future__ import annotations

import numpy as np

from rlbam.agents.dql.config import DQLConfig
from rlbam.agents.replay.torch_state import linear_init
from rlbam.world.observation import OBS_DIM
from rlbam.world.scene import N_ACTIONS

PARAM_NAMES: tuple[str, ...] = ("W1", "b1", "W2", "b2", "W3", "b3")


def layer_shapes(config: DQLConfig) -> list[tuple[int, ...]]:
    h1, h2 = config.hidden
    return [(OBS_DIM, h1), (h1,), (h1, h2), (h2,), (h2, N_ACTIONS), (N_ACTIONS,)]


def initial_params(config: DQLConfig) -> dict[str, np.ndarray]:
    """The initial weights of ``config.seed`` (float64, ``W`` as [in, out]): PyTorch's default
    ``nn.Linear`` law drawn with numpy from their own stream, so both backends start from the
    same network."""
    return linear_init(np.random.default_rng([config.seed, 0x1417]), PARAM_NAMES, layer_shapes(config))


__all__ = ["PARAM_NAMES", "initial_params", "layer_shapes"]

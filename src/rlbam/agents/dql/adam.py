"""Adam's per-step constants, shared by DQL's numpy learner and its torch reference so that both
round them alike (each a number of the learner's dtype).

The step is torch.optim.Adam's (single tensor, no weight decay, no AMSGrad) written as plain
elementwise operations, each correctly rounded, in this order:

    m     += (1 - b1) * (g - m)
    v      = b2 * v ;  v += ((1 - b2) * g) * g
    denom  = sqrt(v) / sqrt(1 - b2^t) + eps
    p     += (-lr / (1 - b1^t)) * (m / denom)

and every :data:`ADAM_FLUSH_EVERY` steps first moments below the smallest normal number are set
to 0 (:meth:`rlbam.agents.dql.fast.NumpyLearner._adam` says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import DTypeLike

#: Adam steps between flushes of subnormal first moments.
ADAM_FLUSH_EVERY = 16


@dataclass(frozen=True)
class AdamConstants:
    """The scalars of Adam's step ``t``, each already rounded to the learner's dtype."""

    one_minus_b1: np.floating
    b2: np.floating
    one_minus_b2: np.floating
    bias2_sqrt: np.floating  # sqrt(1 - b2^t)
    eps: np.floating
    step: np.floating  # -lr / (1 - b1^t)


def adam_constants(config: Any, t: int, dtype: DTypeLike) -> AdamConstants:
    """The constants of step ``t`` (1 for the first) for a config with ``adam_betas``,
    ``adam_eps`` and ``learning_rate``, computed in float64 and rounded once to ``dtype``."""
    b1, b2 = config.adam_betas

    def dt(x: float) -> np.floating:
        return cast(np.floating, np.asarray(x, dtype=dtype)[()])  # the dtype's number nearest x

    return AdamConstants(
        one_minus_b1=dt(1.0 - b1), b2=dt(b2), one_minus_b2=dt(1.0 - b2),
        bias2_sqrt=dt(math.sqrt(1.0 - b2 ** t)), eps=dt(config.adam_eps),
        step=dt(-config.learning_rate / (1.0 - b1 ** t)),
    )


__all__ = ["ADAM_FLUSH_EVERY", "AdamConstants", "adam_constants"]

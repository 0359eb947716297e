"""DQL: deep Q-learning (paper, Eq. 1 with a neural network; Sec. IV hyper-parameters).

The Q-function is an MLP ``obs (131) -> 128 -> 64 -> 8`` with ReLU (paper), trained by
experience replay against a target network that is refreshed every ``N`` episodes (paper),
with Adam at learning rate 0.0016 and gamma 0.988 (paper). One gradient step per env step
once the replay buffer holds ``warmup_steps`` transitions. The TD target of Eq. 1,

    y = r + gamma * max_a' Q_target(s', a')      (y = r when the step terminated),

bootstraps through a truncation (it is not terminal, docs/design.md#the-trial-and-its-reward).

Two interchangeable backends compute the same thing (``DQLConfig.backend``):

* ``"torch"`` -- the reference, a plain CleanRL-style PyTorch learner (``nn.Sequential``,
  Adam in elementwise torch operations, ``F.smooth_l1_loss``, optional ``clip_grad_norm_``).
* ``"numpy"`` (default) -- the fast path: the same MLP forward/backward written out in
  numpy, with the weights of R runs stacked as ``[R, in, out]`` so that :class:`DQLBatch`
  trains several seeds in lockstep in one process; a single :class:`DQLAgent` is the R = 1
  case of exactly the same code. Adam is one numba-compiled pass, bit for bit its readable numpy reference (:mod:`.adam`); the torch
  backend takes the same step with the same elementwise torch operations, and the numpy
  backend needs no torch at all (torch is the ``[torch]`` extra).
  The numpy path is tested to equal the torch path (same initial weights, same batches ->
  the same Q-values and weights after many updates: to ~1e-14 in float64, ~1e-5 in float32)
  and a seed trained inside a batch to equal, bit for bit, the same seed trained alone.

Both backends draw the initial weights from the agent's seed with numpy (PyTorch's default
``nn.Linear`` law, U(-1/sqrt(fan_in), +1/sqrt(fan_in)) for weights and biases), so the two
backends start from the same network; replay sampling, exploration and greedy ties use the
agent's own ``numpy.random.Generator``. Same config -> the same run, bit for bit.

Speed notes (about 0.25 ms per env step and run, most of it the dense products on a batch
of 64): all parameters of all runs live in one flat buffer, so Adam is one kernel call; the
target network is evaluated only on the sampled transitions that did not terminate (in this
task most do, once the policy is decent); next observations are gathered only for those;
subnormal Adam moments are flushed (they made a step 5x slower); and BLAS (and torch) are kept
to one thread (:func:`limit_threads`) -- two threads on two cores collapse 15-30x as soon as
the other core is busy. Running R seeds in lockstep shares the Python overhead of each step.

The package, module by module: :mod:`.config` (every setting), :mod:`.reference` (the torch
learner, Eq. 1 top to bottom), :mod:`.fast` (the numpy learner), :mod:`.adam` (Adam's step, for both),
:mod:`.params` (the initial
weights and their canonical layout) and :mod:`.agent` (the agent and the lockstep batch). The
replay buffer, the learner shell, the torch state moves, the TD step and the thread limits are
the replay layer's, which the set network shares (:mod:`rlbam.agents.replay`). Checkpoints are :mod:`rlbam.agents.checkpoint`'s (docs/design.md#checkpoints).

Inside layer 4 (:mod:`rlbam.agents`): may import the rest of it and what it may,
:mod:`rlbam.envs`, :mod:`rlbam.world` and :mod:`rlbam.files`.
"""

from rlbam.agents.dql.agent import DQLAgent, DQLBatch
from rlbam.agents.dql.config import BACKENDS, DQLConfig
from rlbam.agents.dql.params import initial_params

__all__ = ["BACKENDS", "DQLAgent", "DQLBatch", "DQLConfig", "initial_params"]

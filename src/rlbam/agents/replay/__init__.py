"""The replay-learner layer every deep Q learner shares (DQL, the crowd set network).

:mod:`.shell` (:class:`ReplayAgent`, the agent verbs and checkpoint over R lockstepped runs),
:mod:`.buffer` (experience replay), :mod:`.torch_state` (the ``nn.Linear`` initial law, the
canonical layout's torch moves, the TD step), :mod:`.settings` (the shared settings' checks) and
:mod:`.threads` (one BLAS and torch thread). A new replay learner supplies its config, its network
(a learner object: :mod:`.shell` says what it offers) and its ``obs_dim``.

Inside layer 4 (:mod:`rlbam.agents`): may import the rest of it and what it may,
:mod:`rlbam.envs`, :mod:`rlbam.world` and :mod:`rlbam.files`.
"""

from rlbam.agents.replay.settings import check_replay_settings
from rlbam.agents.replay.shell import Core, ReplayAgent
from rlbam.agents.replay.threads import THREAD_VARS, limit_threads

__all__ = ["THREAD_VARS", "Core", "ReplayAgent", "check_replay_settings", "limit_threads"]

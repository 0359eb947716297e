"""The results store of a study is the run store (:mod:`rlbam.run_store`): one directory, one
record per finished run, the same files and names as ``rlbam train --out`` writes
(docs/design.md#run-records). Kept as the study's name for it."""

from __future__ import annotations

from rlbam.run_record import RESULTS_HASH, RUN_FORMAT, content_hash, results_hash
from rlbam.run_store import RunSpec, RunStore

StudyStore = RunStore

__all__ = ["RESULTS_HASH", "RUN_FORMAT", "RunSpec", "RunStore", "StudyStore", "content_hash", "results_hash"]

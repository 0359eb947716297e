"""Files are data: the strict readers and writers every layer above uses.

Strict JSON (:mod:`~rlbam.files.jsonio`), npz without pickles (:mod:`~rlbam.files.npz_file`),
atomic writes (:mod:`~rlbam.files.atomic_io`), the checks of user-given settings
(:mod:`~rlbam.files.checks`), the run record and its store (:mod:`~rlbam.files.run_record`,
:mod:`~rlbam.files.run_store`) and the SB3 zip read as data (:mod:`~rlbam.files.sb3_zip`).

Layer 0: imports nothing else of rlbam.
"""

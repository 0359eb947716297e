"""rlbam.learning.kernels.warm (docs/design.md#compiled-kernels-the-first-run): it compiles exactly the
specialisation training and evaluation use, so that after it they compile nothing more; and the
tabular kernel's k-th smallest window length is numpy's sort's."""

from __future__ import annotations

import os

import numpy as np
import pytest

from rlbam.learning import kernels
from rlbam.agents import tabular_kernel
from rlbam.learning import walk_kernel
from rlbam.learning.training import TrainConfig, evaluate_run, train_many
from rlbam.study.grid import build_config


def test_after_warm_training_and_evaluation_compile_no_other_specialisation(monkeypatch):
    kernels.warm()
    warmed = {f: list(f.signatures) for f in (tabular_kernel.train_run, walk_kernel.play_walks, walk_kernel.sum_returns)}
    assert all(len(sigs) == 1 for sigs in warmed.values())
    calls = {f.__name__: 0 for f in warmed}
    for module, f in ((tabular_kernel, tabular_kernel.train_run), (walk_kernel, walk_kernel.play_walks),
                      (walk_kernel, walk_kernel.sum_returns)):
        def counted(*args, _f=f):
            calls[_f.__name__] += 1
            return _f(*args)
        monkeypatch.setattr(module, f.__name__, counted)
    specs = build_config("quick").specs()  # a study's own runs: VQL under HAB, MOL under EPS
    picked = [next(s for s in specs if (s.method, s.mode) == mm) for mm in (("vql", "hab"), ("mol", "eps"))]
    runs = train_many([TrainConfig.from_dict({**s.config["train"], "episodes": 40}) for s in picked])
    for run in runs:
        evaluate_run(run, iterations=2, seed=0, heldout=20, stress=True, draws=1)
    assert all(calls.values()), calls  # the real callers did call each kernel
    for f, sigs in warmed.items():
        assert f.signatures == sigs, f  # the real callers found the warmed specialisation


def test_warm_names_what_it_knows():
    kernels.warm(["walks"])
    with pytest.raises(ValueError, match="unknown kernels"):
        kernels.warm(["tabular", "nope"])
    with pytest.raises(ValueError, match="unknown kernels"):
        kernels.warm_in_background(["nope"])


def test_warm_in_background_ends_cleanly():
    process = kernels.warm_in_background(["walks"])
    if process is not None:  # a platform without fork returns None
        process.join(120)
        assert process.exitcode == 0


def test_a_warm_cache_is_marked_and_no_warm_up_starts_until_the_mark_is_stale(monkeypatch):
    """warm() of every kernel marks the cache warm (kernels.is_warm, read without numba's import);
    warm_in_background then starts no process. Another NUMBA_CACHE_DIR, or a kernel's cache files
    not as they were, make the mark stale."""
    kernels.warm(["walks"])
    kernels.warm()
    if not kernels.is_warm():
        pytest.skip("numba's cache is not beside the kernels' sources here: no mark, a warm-up every time")
    assert kernels.warm_in_background() is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", os.environ.get("NUMBA_CACHE_DIR", "") + "/somewhere-else")
    assert not kernels.is_warm()
    monkeypatch.undo()
    assert kernels.is_warm()
    monkeypatch.setattr(kernels, "SOURCES", kernels.SOURCES[1:])  # the tabular kernel's files not among them
    assert not kernels.is_warm()


@pytest.mark.parametrize("seed", range(5))
def test_kth_smallest_is_numpy_s_sort(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        lengths = rng.integers(1, int(rng.integers(2, 40)), size=int(rng.integers(1, 120))).astype(np.int64)
        k = int(rng.integers(lengths.size))
        assert tabular_kernel.kth_smallest(lengths, k) == np.sort(lengths)[k]

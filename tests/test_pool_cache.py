"""The on-disk scene pool cache (rlbam.envs.pool_cache): what a study's workers share must be
the very pool they would build, and a damaged or stale file must never be used."""

from __future__ import annotations

import numpy as np
import pytest

from rlbam.envs import pool_cache
from rlbam.envs.gaze import GazeEnv, Trial
from rlbam.files import npz_file
from rlbam.world.saliency import PAPER, profile_from_dict
from rlbam.world.training_scenes import HARD_SHARES

HARD = tuple(sorted(HARD_SHARES.items()))
#: The paper's profile under a name of its own: an unregistered profile's pools are built each
#: time an env asks (no in-process cache), so every call below goes to the disk cache.
PROFILE = profile_from_dict({**PAPER.to_dict(), "name": "pool-cache-test"})


def _build_pool(source, frames, seed, profile, scene_pool, hard):
    assert profile is PAPER
    return GazeEnv(source, sim_frames=frames, sim_seed=seed, profile=PROFILE, scene_pool=scene_pool,
                   hard_scenes=dict(hard)).trials


@pytest.fixture
def cache(tmp_path):
    pool_cache.use(tmp_path)
    yield tmp_path
    pool_cache.use(None)


def _assert_same(built, loaded):
    assert len(built) == len(loaded)
    for a, b in zip(built, loaded):
        # the scene, every number of it of the same Python type (a JSON dump prints them alike)
        assert repr(a.scene) == repr(b.scene) and a.scene.content == b.scene.content
        for p, q in zip(a.scene.persons, b.scene.persons):
            assert [type(getattr(p, f)) for f in ("slot", "x", "y", "theta_deg", "eam")] == \
                   [type(getattr(q, f)) for f in ("slot", "x", "y", "theta_deg", "eam")]
        assert type(a.scene.t) is type(b.scene.t)
        assert (a.goal, a.source) == (b.goal, b.source) and type(a.goal) is type(b.goal)
        for name in ("ea", "azimuth", "proxemics", "social", "base_obs"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name


def _only_file(folder):
    files = list(folder.glob("*.npz"))
    assert len(files) == 1
    return files[0]


@pytest.mark.parametrize("source, frames, scene_pool", [("sim", 300, "stratified"), ("sim", 200, "pool-2000"),
                                                         ("heldout", 200, "stratified")])
def test_a_cached_pool_reads_back_as_the_pool_built(cache, source, frames, scene_pool):
    pool_cache.use(None)
    built = _build_pool(source, frames, 7, PAPER, scene_pool, HARD)
    pool_cache.use(cache)
    first = _build_pool(source, frames, 7, PAPER, scene_pool, HARD)  # built, then written
    path = _only_file(cache)
    loaded = pool_cache.load(path, npz_file.meta(np.load(path), path)["key"], Trial)
    assert loaded is not None
    _assert_same(built, first)
    _assert_same(built, loaded)
    _assert_same(built, _build_pool(source, frames, 7, PAPER, scene_pool, HARD))  # read from the file


def test_every_setting_of_a_pool_has_a_file_of_its_own(cache):
    _build_pool("sim", 100, 1, PAPER, "stratified", HARD)
    _build_pool("sim", 100, 2, PAPER, "stratified", HARD)
    _build_pool("sim", 120, 1, PAPER, "stratified", HARD)
    _build_pool("sim", 100, 1, PAPER, "stratified", (("distance", 0.1),))
    _build_pool("heldout", 100, 1, PAPER, "stratified", HARD)
    assert len(list(cache.glob("*.npz"))) == 5


def _spoil_truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _spoil_value(path):
    """A well-formed archive whose numbers differ from what its digest says."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["goal"] = (arrays["goal"] + 1) % 8
    np.savez(path, **arrays)


def _spoil_key(path):
    """A whole file made for another pool (e.g. by older code) under this pool's name."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = npz_file.meta(data, path)
    meta["key"] = meta["key"].replace('"seed": 7', '"seed": 8')
    npz_file.write(path, arrays, meta)


@pytest.mark.parametrize("spoil", [_spoil_truncate, _spoil_value, _spoil_key, lambda p: p.write_bytes(b"")])
def test_a_damaged_or_stale_file_is_rebuilt_never_used(cache, spoil):
    built = _build_pool("sim", 150, 7, PAPER, "stratified", HARD)
    path = _only_file(cache)
    key = npz_file.meta(np.load(path), path)["key"]
    spoil(path)
    assert pool_cache.load(path, key, Trial) is None
    again = _build_pool("sim", 150, 7, PAPER, "stratified", HARD)
    _assert_same(built, again)
    rewritten = pool_cache.load(path, key, Trial)  # rewritten whole
    assert rewritten is not None
    _assert_same(built, rewritten)


def test_the_key_names_the_code_that_makes_pools():
    key = pool_cache.pool_key("sim", 2000, 0, PAPER.to_dict(), "stratified", HARD)
    assert key["code"] == pool_cache.code_version() and len(key["code"]) == 64
    assert key["profile"] == PAPER.to_dict()
    # a held-out pool is sample_frames' whatever the training scene pool: one file for all
    assert pool_cache.pool_key("heldout", 10, 0, {}, "stratified", HARD) == pool_cache.pool_key("heldout", 10, 0, {}, "pool-2000", ())


def test_without_a_cache_folder_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pool_cache.use(None)
    _build_pool("sim", 50, 3, PAPER, "stratified", HARD)
    assert not list(tmp_path.rglob("*.npz"))

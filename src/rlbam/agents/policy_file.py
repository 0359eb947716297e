"""The exported gaze policy: an MLP's weights in one ``.npz`` that numpy runs without torch.

This is what goes on the robot. The file holds ``W0, b0, W1, b1, ...`` (``W`` shaped
``(in, out)``, ReLU between layers, none after the last) and a JSON ``meta`` record (input
size, the eight target names, where it came from), written by :func:`rlbam.files.npz_file.write` as
every rlbam ``.npz`` is. Loading checks shapes and names the array that is wrong. It is a
deployment format, not a checkpoint: it holds the greedy network only
(docs/design.md#checkpoints).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlbam.files import npz_file
from rlbam.files.checks import check_int
from rlbam.world.scene import TARGETS

FORMAT = "rlbam-mlp-policy/1"
#: The ceilings of a policy file (docs/design.md#policy-file-bounds): far beyond the paper's
#: 131-128-64-8 network, low enough that a decision takes milliseconds and a few hundred MB at
#: most. A file beyond them is refused at load from its arrays' headers, before allocation.
MAX_LAYERS = 16
MAX_WIDTH = 4096
MAX_PARAMETERS = 1_000_000


def check_bounds(shapes: dict[str, tuple[int, ...]], where: str = "policy") -> None:
    """ValueError naming the array and its size when a layer count, a width or the parameter
    total passes the ceilings above."""
    n_layers = sum(1 for k in shapes if k.startswith("W"))
    if n_layers > MAX_LAYERS:
        raise ValueError(f"{where}: {n_layers} layers; at most {MAX_LAYERS} are run")
    total = 0
    for name, shp in shapes.items():
        if any(d > MAX_WIDTH for d in shp):
            raise ValueError(f"{where}: {name} has shape {shp}; layer widths are at most {MAX_WIDTH}")
        total += int(np.prod(shp, dtype=np.int64))
    if total > MAX_PARAMETERS:
        raise ValueError(f"{where}: {total} parameters; at most {MAX_PARAMETERS} are run")


@dataclass
class MLPPolicy:
    """A greedy policy from an MLP's Q-values: ``act`` is the argmax, as on the robot."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    name: str = "dql-numpy"

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.biases) or not self.weights:
            raise ValueError("policy: need as many biases as weight matrices, at least one layer")
        check_bounds({**{f"W{i}": np.shape(w) for i, w in enumerate(self.weights)},
                      **{f"b{i}": np.shape(b) for i, b in enumerate(self.biases)}})
        for kind, arrays in (("W", self.weights), ("b", self.biases)):
            for i, a in enumerate(arrays):
                a = np.asarray(a)
                if a.dtype.kind not in "biuf":  # complex, strings, objects: not weights
                    raise ValueError(f"policy: {kind}{i}: must hold real numbers (got {a.dtype})")
                # a NaN weight makes every Q NaN, and argmax then answers person1 forever
                with np.errstate(over="ignore"):
                    finite = np.isfinite(a.astype(np.float32) if a.dtype.kind == "f" else a).all()
                if not finite:
                    raise ValueError(f"policy: {kind}{i}: holds NaN or infinite values (or values beyond float32)")
        # Stored as float32 (what training computes), run in float64: the forward pass is then
        # within float32 rounding of torch's (|dQ| < 1e-5 on Q of tens) at negligible cost.
        self.weights = [np.ascontiguousarray(w, dtype=np.float32).astype(np.float64) for w in self.weights]
        self.biases = [np.ascontiguousarray(b, dtype=np.float32).astype(np.float64) for b in self.biases]
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[1],):
                raise ValueError(f"policy: W{i} {w.shape} and b{i} {b.shape} do not fit")
            if i and w.shape[0] != self.weights[i - 1].shape[1]:
                raise ValueError(f"policy: W{i} takes {w.shape[0]} inputs, layer {i - 1} gives {self.weights[i - 1].shape[1]}")
        if self.weights[-1].shape[1] != len(TARGETS):
            raise ValueError(f"policy: the last layer must give {len(TARGETS)} Q-values, gives {self.weights[-1].shape[1]}")

    @property
    def obs_dim(self) -> int:
        return self.weights[0].shape[0]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of one observation (8,) or a batch (n, 8)."""
        x = np.asarray(obs, dtype=np.float64)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w
            x += b  # in place: the robot's every decision, one array fewer per layer
            if i < last:
                np.maximum(x, 0.0, out=x)
        return x

    def greedy(self, q: np.ndarray) -> int:
        return int(np.argmax(q))  # as on the robot: the first of equal Q-values

    def act(self, obs: np.ndarray) -> int:
        return self.greedy(self.q_values(obs))

    def save(self, path: str | Path) -> Path:
        arrays: dict[str, np.ndarray] = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            arrays[f"W{i}"], arrays[f"b{i}"] = w.astype(np.float32), b.astype(np.float32)
        return npz_file.write(path, arrays, {"format": FORMAT, "targets": list(TARGETS), "obs_dim": self.obs_dim, **self.meta})

    @classmethod
    def load(cls, path: str | Path) -> MLPPolicy:
        """The policy in ``path``; a damaged file is one :class:`~rlbam.files.npz_file.NpzFileError`
        naming the file and the part (docs/design.md#damaged-policy-files)."""
        with npz_file.open_npz(path) as data:
            if "meta" not in data.files:
                raise npz_file.NpzFileError(path, "meta", "missing: not an rlbam policy file")
            meta = npz_file.meta(data, path)
            if meta.get("format") != FORMAT:
                raise npz_file.NpzFileError(path, "meta.format", f"{meta.get('format')!r}, expected {FORMAT!r}")
            if meta.get("targets") != list(TARGETS):
                raise npz_file.NpzFileError(path, "meta.targets", f"{meta.get('targets')!r} differ from {list(TARGETS)!r}")
            n = sum(1 for k in data.files if k.startswith("W"))
            if n == 0:
                raise npz_file.NpzFileError(path, "W0", "missing array (no layers)")
            try:  # from the headers: a file that declares a huge array is refused before it is read
                check_bounds({k: npz_file.shape(data, k, path) for k in data.files if k[:1] in "Wb"})
            except ValueError as exc:
                raise npz_file.NpzFileError(path, "weights", str(exc).removeprefix("policy: ")) from None
            weights = [npz_file.array(data, f"W{i}", path) for i in range(n)]
            biases = [npz_file.array(data, f"b{i}", path) for i in range(n)]
        try:
            return cls(weights, biases, {k: v for k, v in meta.items() if k not in ("format", "targets", "obs_dim")})
        except ValueError as exc:
            raise npz_file.NpzFileError(path, "weights", str(exc).removeprefix("policy: ")) from None



# ------------------------------------------------------------------------------------------
# the set network (docs/design.md#crowds-beyond-six)
# ------------------------------------------------------------------------------------------
SET_FORMAT = "rlbam-set-policy/1"
SET_PARAM_NAMES: tuple[str, ...] = ("phi_W1", "phi_b1", "phi_W2", "phi_b2", "rho_W1", "rho_b1", "rho_W2", "rho_b2")


@dataclass
class SetPolicy:
    """The permutation-invariant set Q-network in numpy: the robot's forward of
    :class:`rlbam.agents.set_q.SetQAgent`, for scenes of up to ``max_persons`` persons.

    ``q_values`` takes a flat token observation of any token count (N + 2 for the N-slot
    scenes it was trained on, 8 for the paper's) and gives one Q per target, ``-inf`` at
    absent ones; ``encode`` makes that observation from a scene and the current gaze.
    """

    params: dict[str, np.ndarray]
    max_persons: int
    meta: dict[str, Any] = field(default_factory=dict)
    name: str = "set-numpy"

    def __post_init__(self) -> None:
        from rlbam.world.tokens import TOKEN_DIM

        missing = [k for k in SET_PARAM_NAMES if k not in self.params]
        if missing:
            raise ValueError(f"policy: the set network lacks {', '.join(missing)}")
        from rlbam.world.scene import SLOT_LIMIT

        check_int("policy: max_persons", self.max_persons, lo=1, hi=SLOT_LIMIT)
        check_bounds({k: np.shape(self.params[k]) for k in SET_PARAM_NAMES})
        # float32 as trained, run in float64 (as MLPPolicy)
        p = {k: np.ascontiguousarray(self.params[k], dtype=np.float32).astype(np.float64) for k in SET_PARAM_NAMES}
        for k, v in p.items():
            if not np.all(np.isfinite(v)):
                raise ValueError(f"policy: {k} holds non-finite values")
        e2 = p["phi_W2"].shape[1]
        expect = {"phi_W1": (TOKEN_DIM, p["phi_W1"].shape[1]), "phi_b1": (p["phi_W1"].shape[1],),
                  "phi_W2": (p["phi_W1"].shape[1], e2), "phi_b2": (e2,),
                  "rho_W1": (4 * e2, p["rho_W1"].shape[1]), "rho_b1": (p["rho_W1"].shape[1],),
                  "rho_W2": (p["rho_W1"].shape[1], 1), "rho_b2": (1,)}
        for k, shape in expect.items():
            if p[k].shape != shape:
                raise ValueError(f"policy: {k} has shape {p[k].shape}, expected {shape}")
        self.params = p
        # rho's first layer split: the token's part and the max-, mean- and sum-pool parts
        self._rho_e, self._rho_max, self._rho_mean, self._rho_sum = (p["rho_W1"][k * e2:(k + 1) * e2] for k in range(4))

    @property
    def targets(self) -> tuple[str, ...]:
        from rlbam.world.scene import targets

        return targets(self.max_persons)

    def encode(self, scene: Any, gaze: int, profile: Any = None) -> np.ndarray:
        """The flat token observation of ``scene`` (padded to ``max_persons``) gazing at ``gaze``."""
        from rlbam.world.saliency import PAPER
        from rlbam.world.tokens import encode_flat

        return encode_flat(scene, self.max_persons, gaze, PAPER if profile is None else profile)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of one flat token observation (T,), or of a batch (n, T * D) -> (n, T)."""
        from rlbam.world.scene import MAX_PERSONS
        from rlbam.world.tokens import as_tokens, present_mask

        x = np.asarray(obs, dtype=np.float64)
        single = x.ndim == 1
        tokens = as_tokens(x.reshape(1, -1) if single else x)
        p = self.params
        mask = present_mask(tokens)
        e = np.maximum(tokens @ p["phi_W1"] + p["phi_b1"], 0.0)
        e = np.maximum(e @ p["phi_W2"] + p["phi_b2"], 0.0)
        e *= mask[..., None]
        count = np.maximum(mask.sum(axis=1, keepdims=True), 1)
        total = e.sum(axis=1)
        context = e.max(axis=1) @ self._rho_max + (total / count) @ self._rho_mean + (total / MAX_PERSONS) @ self._rho_sum
        h = np.maximum(e @ self._rho_e + context[:, None, :] + p["rho_b1"], 0.0)
        q = (h @ p["rho_W2"])[..., 0] + p["rho_b2"][0]
        q[~mask] = -np.inf
        return q[0] if single else q

    def greedy(self, q: np.ndarray) -> int:
        return int(np.argmax(q))  # as on the robot: the first of equal Q-values

    def act(self, obs: np.ndarray) -> int:
        return self.greedy(self.q_values(obs))

    def save(self, path: str | Path) -> Path:
        arrays = {k: v.astype(np.float32) for k, v in self.params.items()}
        meta = {"format": SET_FORMAT, "targets": list(self.targets), "max_persons": self.max_persons, **self.meta}
        return npz_file.write(path, arrays, meta)

    @classmethod
    def load(cls, path: str | Path) -> SetPolicy:
        """The set policy in ``path``; a damaged file is one :class:`~rlbam.files.npz_file.NpzFileError`
        naming the file and the part, as for the MLP (docs/design.md#damaged-policy-files)."""
        with npz_file.open_npz(path) as data:
            meta = npz_file.meta(data, path)
            if meta.get("format") != SET_FORMAT:
                raise npz_file.NpzFileError(path, "meta.format", f"{meta.get('format')!r}, expected {SET_FORMAT!r}")
            try:
                check_bounds({k: npz_file.shape(data, k, path) for k in SET_PARAM_NAMES})
            except ValueError as exc:
                raise npz_file.NpzFileError(path, "weights", str(exc).removeprefix("policy: ")) from None
            params = {k: npz_file.array(data, k, path) for k in SET_PARAM_NAMES}
        try:
            policy = cls(params, meta.get("max_persons"),  # type: ignore[arg-type]  # any JSON value: checked by check_int
                         {k: v for k, v in meta.items() if k not in ("format", "targets", "max_persons")})
        except ValueError as exc:
            raise npz_file.NpzFileError(path, "weights", str(exc).removeprefix("policy: ")) from None
        if meta.get("targets") != list(policy.targets):
            raise npz_file.NpzFileError(path, "meta.targets", f"{meta.get('targets')!r} differ from {list(policy.targets)!r}")
        return policy


def load_policy(path: str | Path) -> MLPPolicy | SetPolicy:
    """The policy file at ``path``, of either kind: the paper's MLP (``rlbam-mlp-policy/1``) or
    the set network (``rlbam-set-policy/1``), told apart by the format its meta record names."""
    with npz_file.open_npz(path) as data:
        kind = npz_file.meta(data, path).get("format")
    return SetPolicy.load(path) if kind == SET_FORMAT else MLPPolicy.load(path)

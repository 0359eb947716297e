"""The exported gaze policy: an MLP's weights in one ``.npz`` that numpy runs without torch.

This is what goes on the robot. The file holds ``W0, b0, W1, b1, ...`` (``W`` shaped
``(in, out)``, ReLU between layers, none after the last) and a JSON ``meta`` record (input
size, the eight target names, where it came from). Loading checks shapes and names the array
that is wrong.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlbam import jsonio, npz_file
from rlbam.atomic_io import atomic_write_bytes
from rlbam.scene import TARGETS

FORMAT = "rlbam-mlp-policy/1"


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
            x = x @ w + b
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
        meta = {"format": FORMAT, "targets": list(TARGETS), "obs_dim": self.obs_dim, **self.meta}
        arrays["meta"] = np.frombuffer(jsonio.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> MLPPolicy:
        """The policy in ``path``; a damaged file is one :class:`~rlbam.npz_file.NpzFileError`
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
            weights = [npz_file.array(data, f"W{i}", path) for i in range(n)]
            biases = [npz_file.array(data, f"b{i}", path) for i in range(n)]
        try:
            return cls(weights, biases, {k: v for k, v in meta.items() if k not in ("format", "targets", "obs_dim")})
        except ValueError as exc:
            raise npz_file.NpzFileError(path, "weights", str(exc).removeprefix("policy: ")) from None

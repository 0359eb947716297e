"""Marks for tests that need an optional extra (the package's core runs without them)."""

from __future__ import annotations

import pytest

try:  # the [torch] extra: the torch reference learner, the set network, SB3 and ONNX export
    import torch  # noqa: F401
except ImportError:
    HAS_TORCH = False
else:
    HAS_TORCH = True

needs_torch = pytest.mark.skipif(not HAS_TORCH, reason="needs PyTorch, the [torch] extra: pip install 'rlbam[torch]'")

__all__ = ["HAS_TORCH", "needs_torch"]

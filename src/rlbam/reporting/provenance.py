"""The code a report was made with: rlbam's version and, in a git work tree, its commit."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import rlbam


def code_version() -> dict[str, Any]:
    """rlbam's version and, when the package sits in a git work tree, its commit."""
    info: dict[str, Any] = {"version": getattr(rlbam, "__version__", None), "commit": None, "dirty": None}
    pkg = Path(rlbam.__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(pkg), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            info["commit"] = out.stdout.strip()
            st = subprocess.run(["git", "-C", str(pkg), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
            info["dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return info

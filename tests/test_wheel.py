"""The wheel is a released tool: it builds, holds the shipped files (examples, the ROS launch and
RViz files, the package data, py.typed, the licence), and installed alone into a clean venv it runs
``rlbam --help``, ``--version``, ``python -m rlbam`` and a one-run train."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # built from a copy of what the wheel is made of: an in-tree build leaves build/ behind, whose
    # second launch/gaze.launch roslaunch then refuses ("multiple files named gaze.launch")
    tree = tmp_path_factory.mktemp("tree")
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, tree / name)
    for folder in ("src", "examples", "launch", "rviz"):
        shutil.copytree(ROOT / folder, tree / folder, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    out = tmp_path_factory.mktemp("wheel")
    # --no-build-isolation: build with the setuptools installed here, so nothing downloads
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(tree)], check=True, capture_output=True, text=True, timeout=600)
    (path,) = out.glob("rlbam-*.whl")
    return path


def test_the_wheel_holds_the_shipped_files(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("examples", "launch", "rviz"):
        shipped = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*") if p.is_file())
        assert shipped, folder
        for name in shipped:
            assert f"rlbam/share/{name}" in names, name
    assert "rlbam/py.typed" in names and "rlbam/__main__.py" in names
    assert any(n.startswith("rlbam/world/data/") and n.endswith(".json") for n in names)
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "benchmarks/", "scripts/")) for n in names)


def test_the_wheel_installed_alone_runs(wheel, tmp_path):
    venv = tmp_path / "venv"
    # --system-site-packages: the dependencies come from this Python, so nothing downloads; the
    # wheel itself goes into the venv (--ignore-installed: this checkout is installed outside it), whose
    # site-packages come first on sys.path
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=300)
    py, rlbam = venv / "bin" / "python", venv / "bin" / "rlbam"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed", str(wheel)], check=True,
                   capture_output=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # not this checkout's src
    env["MPLBACKEND"] = "Agg"

    def run(*args: str) -> str:
        result = subprocess.run(list(args), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
        return result.stdout

    where = run(str(py), "-c", "import rlbam, rlbam.files.share as s; print(rlbam.__file__); print(s.shared_path('launch'))")
    module, launch = where.split()
    assert Path(module).is_relative_to(venv) and Path(launch).is_relative_to(venv)
    assert (Path(launch) / "gaze.launch").is_file()
    assert "train" in run(str(rlbam), "--help")
    from rlbam import __version__

    assert run(str(rlbam), "--version").strip() == run(str(py), "-m", "rlbam", "--version").strip() == f"rlbam {__version__}"
    run(str(rlbam), "train", "--method", "vql", "--episodes", "20", "--no-evaluate", "--out", "run")
    assert len(list((tmp_path / "run" / "runs").glob("vql-*.json"))) == 1
    assert len(list((tmp_path / "run" / "agents").glob("vql-*.npz"))) == 1

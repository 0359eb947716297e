"""The light install: without the [torch] extra the numpy DQL, the study and its report run, and
what needs torch says which extra to install. torch is made unimportable in a subprocess (a
meta-path blocker in a sitecustomize, so the study's worker processes have it too)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BLOCKER = '''
import sys

class _NoTorch:
    """No torch in this process: what a pip install without rlbam[torch] gives."""
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, _NoTorch())
'''


def _run_without_torch(tmp_path: Path, code: str, timeout: float = 600) -> subprocess.CompletedProcess:
    site = tmp_path / "notorch"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=tmp_path, capture_output=True,
                          text=True, timeout=timeout)


def test_the_blocker_blocks(tmp_path):
    # the check must be able to fail: in that process torch really cannot be imported
    result = _run_without_torch(tmp_path, "import torch")
    assert result.returncode != 0 and "No module named 'torch'" in result.stderr


def test_the_study_and_its_report_run_without_torch(tmp_path):
    result = _run_without_torch(tmp_path, """
        import sys
        from typer.testing import CliRunner
        from rlbam.cli import app

        out = "study"
        r = CliRunner().invoke(app, ["study", "--scale", "quick", "--seeds", "0", "--episodes", "40",
                                     "--workers", "2", "--out", out])
        print(r.output)
        assert r.exit_code == 0, r.output
        assert "torch" not in sys.modules
        print("NO TORCH OK")
    """)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "NO TORCH OK" in result.stdout
    study = tmp_path / "study"
    assert len(list((study / "runs").glob("dql-*.json"))) == 2  # DQL-EPS and DQL-HAB, numpy's Adam
    assert (study / "report.html").is_file() and (study / "report.md").is_file()


@pytest.mark.parametrize("code, extra", [
    ("from rlbam.agents.dql import DQLAgent, DQLConfig; DQLAgent(DQLConfig(backend='torch'))", "torch"),
    ("from rlbam.agents.registry import learner_spec; from rlbam.agents.set_q import SetQAgent, SetQConfig; "
     "SetQAgent(SetQConfig())", "torch"),
    ("from rlbam.files.sb3_zip import read_dqn_weights; read_dqn_weights('missing.zip', 131, 8)", "torch"),
])
def test_what_needs_torch_names_the_extra(tmp_path, code, extra):
    result = _run_without_torch(tmp_path, code, timeout=120)
    assert result.returncode != 0
    assert "MissingExtraError" in result.stderr and f"pip install 'rlbam[{extra}]'" in result.stderr, result.stderr[-2000:]


def test_the_command_line_says_which_extra_on_one_line(tmp_path):
    result = _run_without_torch(tmp_path, """
        import sys
        from rlbam.cli import app
        sys.argv = ["rlbam", "train", "--backend", "torch", "--episodes", "5", "--no-evaluate", "--out", "run"]
        app()
    """, timeout=300)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr + result.stdout
    assert "error: backend 'torch'" in result.stdout and "pip install 'rlbam[torch]'" in result.stdout

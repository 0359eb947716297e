"""A model file is data: converting a Stable-Baselines3 zip never runs code from it (issue 18),
and a policy file's layers are bounded before anything is allocated."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlbam.cli import app
from rlbam.agents.policy_file import MLPPolicy
from rlbam.files.sb3_zip import Sb3FileError, read_dqn_weights

torch = pytest.importorskip("torch")  # SB3 zips are torch files: the [torch] extra

runner = CliRunner()


class _Payload:
    """A pickle that creates ``marker`` when it is unpickled: what a hostile model would carry."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _serialized(obj: object) -> str:
    return base64.b64encode(pickle.dumps(obj)).decode()


def _data(marker: Path, *, obs_shape=(131,), n=8, net_arch=(64, 64), kwargs_extra=None) -> dict:
    """The fields of an SB3 DQN's ``data`` member as SB3 2.x writes them, each pickled field a payload."""
    kwargs = {"net_arch": list(net_arch), **(kwargs_extra or {})}
    return {
        "policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": _serialized(_Payload(marker)),
                         "__module__": "stable_baselines3.dqn.policies"},
        "policy_kwargs": kwargs,
        "observation_space": {":type:": "<class 'gymnasium.spaces.box.Box'>", ":serialized:": _serialized(_Payload(marker)),
                              "dtype": "float32", "_shape": list(obs_shape)},
        "action_space": {":type:": "<class 'gymnasium.spaces.discrete.Discrete'>",
                         ":serialized:": _serialized(_Payload(marker)), "n": str(n), "_shape": []},
        "lr_schedule": {":type:": "<class 'stable_baselines3.common.utils.FloatSchedule'>",
                        ":serialized:": _serialized(_Payload(marker))},
        "exploration_schedule": {":type:": "<class 'x'>", ":serialized:": _serialized(_Payload(marker))},
    }


def _state(sizes, seed=0) -> OrderedDict:
    g = torch.Generator().manual_seed(seed)
    state = OrderedDict()
    for net in ("q_net", "q_net_target"):
        for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
            state[f"{net}.q_net.{2 * i}.weight"] = torch.randn(b, a, generator=g)
            state[f"{net}.q_net.{2 * i}.bias"] = torch.randn(b, generator=g)
    return state


def _zip(path: Path, data: dict, policy_pth: bytes) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
        zf.writestr("policy.pth", policy_pth)
        zf.writestr("_stable_baselines3_version", "2.9.2")
    return path


def _pth(obj: object) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def test_a_pickled_payload_in_the_zip_never_runs_and_the_weights_come_through(tmp_path):
    marker = tmp_path / "pwned"
    state = _state([131, 64, 64, 8])
    model = _zip(tmp_path / "model.zip", _data(marker), _pth(state))
    sb3 = pytest.importorskip("stable_baselines3")
    # the attack is real: SB3's own loader runs the payload
    try:
        sb3.DQN.load(str(model), device="cpu")
    except Exception:  # noqa: BLE001  (it fails later; the payload has run by then)
        pass
    assert marker.exists()
    marker.unlink()

    out = tmp_path / "policy.npz"
    result = runner.invoke(app, ["export", "--from-sb3", str(model), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert not marker.exists()
    policy = MLPPolicy.load(out)
    assert np.array_equal(policy.weights[0], state["q_net.q_net.0.weight"].numpy().T.astype(np.float64))
    obs = np.random.default_rng(0).random((50, 131))
    with torch.no_grad():
        net = torch.nn.Sequential(torch.nn.Linear(131, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
                                  torch.nn.Linear(64, 8)).double()
        net.load_state_dict({k.removeprefix("q_net.q_net."): v.double() for k, v in state.items() if k.startswith("q_net.q_net.")})
        q = net(torch.as_tensor(obs)).numpy()
    assert np.abs(policy.q_values(obs) - q).max() < 1e-9


def test_a_pickled_payload_as_the_weights_is_refused_without_running(tmp_path):
    marker = tmp_path / "pwned"
    model = _zip(tmp_path / "model.zip", _data(marker), _pth({"q_net.q_net.0.weight": _Payload(marker)}))
    result = runner.invoke(app, ["export", "--from-sb3", str(model), "--out", str(tmp_path / "p.npz")])
    assert result.exit_code != 0
    assert not marker.exists()
    assert "policy.pth is not a plain state dict of tensors" in result.output
    assert "weights_only" in result.output
    assert not (tmp_path / "p.npz").exists()


@pytest.mark.parametrize("change, says", [
    (dict(obs_shape=(4,)), r"was trained on observations \(4,\)"),
    (dict(n=2), "2 actions"),
    (dict(kwargs_extra={"activation_fn": "<class 'torch.nn.modules.activation.Tanh'>"}), "activation_fn"),
    (dict(kwargs_extra={"features_extractor_class": "<class 'my.Extractor'>"}), "features extractor"),
    (dict(kwargs_extra={"dueling": True}), "policy_kwargs dueling are not supported"),
])
def test_architectures_the_policy_file_cannot_run_are_refused_from_the_plain_fields(tmp_path, change, says):
    marker = tmp_path / "pwned"
    model = _zip(tmp_path / "model.zip", _data(marker, **change), _pth(_state([131, 64, 64, 8])))
    with pytest.raises(Sb3FileError, match=says):
        read_dqn_weights(model, 131, 8)
    assert not marker.exists()


def test_a_zip_bomb_member_is_refused_before_it_is_read(tmp_path, monkeypatch):
    import rlbam.files.sb3_zip as sb3_zip

    model = _zip(tmp_path / "model.zip", _data(tmp_path / "m"), _pth(_state([131, 64, 64, 8])))
    monkeypatch.setattr(sb3_zip, "MAX_WEIGHTS_BYTES", 1000)
    with pytest.raises(Sb3FileError, match="member 'policy.pth' declares .* bytes; at most 1000 are read"):
        read_dqn_weights(model, 131, 8)


def test_the_source_has_no_other_way_to_run_code_from_a_file():
    """The audit of docs/design.md#model-files-are-data, kept true: no pickle, no eval/exec, no
    yaml.load, no np.load that allows pickles, no torch.load without weights_only=True."""
    import re

    src = Path(__file__).resolve().parents[1] / "src" / "rlbam"
    bad = []
    for path in src.rglob("*.py"):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#")[0]
            if re.search(r"\bimport (c?pickle|shelve|marshal|dill|cloudpickle|joblib)\b|\bpickle\.loads?\(|"
                         r"(?<![.\w])(eval|exec)\(|yaml\.(unsafe_)?load\(|allow_pickle\s*=\s*True", code):
                bad.append(f"{path.name}:{number}: {line.strip()}")
            if "torch.load(" in code and "weights_only=True" not in code:
                bad.append(f"{path.name}:{number}: {line.strip()}")
    assert not bad, bad


def _npz_declaring(path: Path, shapes: dict[str, tuple[int, ...]]) -> Path:
    """An .npz whose arrays declare ``shapes`` in their headers but hold no data: reading one
    would fail, so a refusal that names the size proves it came from the header, before allocation."""
    from rlbam.files import jsonio
    from rlbam.agents.policy_file import FORMAT
    from rlbam.world.scene import TARGETS

    with zipfile.ZipFile(path, "w") as zf:
        for name, shape in shapes.items():
            fh = io.BytesIO()
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f4", "fortran_order": False, "shape": shape})
            zf.writestr(f"{name}.npy", fh.getvalue())
        meta = io.BytesIO()
        np.save(meta, np.frombuffer(jsonio.dumps({"format": FORMAT, "targets": list(TARGETS)}).encode(), dtype=np.uint8))
        zf.writestr("meta.npy", meta.getvalue())
    return path


@pytest.mark.parametrize("shapes, says", [
    ({"W0": (131, 2_000_000), "b0": (2_000_000,)}, r"W0 has shape \(131, 2000000\); layer widths are at most 4096"),
    ({**{f"W{i}": (8, 8) for i in range(17)}, **{f"b{i}": (8,) for i in range(17)}}, "17 layers; at most 16"),
    ({"W0": (4096, 4096), "b0": (4096,), "W1": (4096, 8), "b1": (8,)}, "16814088 parameters; at most 1000000"),
])
def test_a_policy_file_beyond_the_ceilings_is_refused_from_its_headers(tmp_path, shapes, says):
    from rlbam.files.npz_file import NpzFileError
    from rlbam.agents.policy_file import load_policy

    path = _npz_declaring(tmp_path / "huge.npz", shapes)
    with pytest.raises(NpzFileError, match=says):
        load_policy(path)
    result = runner.invoke(app, ["run", "--policy", str(path), "--source", "-", "--seconds", "1"], input="")
    assert result.exit_code == 2 and "at most" in result.output


def test_a_fifo_given_as_the_policy_is_refused_without_waiting_for_a_writer(tmp_path):
    import os

    from rlbam.learning.file_kinds import detect

    fifo = tmp_path / "policy.npz"
    os.mkfifo(fifo)
    assert detect(fifo).kind == "other" and "FIFO" in detect(fifo).description
    # nobody ever writes into it: a read would block the test, and the refusal must not read
    result = runner.invoke(app, ["run", "--policy", str(fifo), "--source", "-", "--seconds", "1"], input="")
    assert result.exit_code == 2 and "not a regular file" in result.output


def test_a_policy_whose_meta_record_nests_too_deeply_is_refused_cleanly(tmp_path):
    from rlbam.learning.file_kinds import detect

    path = tmp_path / "deep.npz"
    deep = ("[" * 100_000 + "]" * 100_000).encode()
    np.savez(path, W0=np.zeros((131, 8), np.float32), b0=np.zeros(8, np.float32), meta=np.frombuffer(deep, np.uint8))
    assert detect(path).kind == "other"  # never raises, even for JSON nested beyond the parser's recursion
    result = runner.invoke(app, ["run", "--policy", str(path), "--source", "-", "--seconds", "1"], input="")
    assert result.exit_code == 2 and "nested deeper" in result.output

"""Loading never runs a file's code (docs/experiments.md, "Loading never runs code").

Each malicious file holds an object whose unpickling would create a marker file (``__reduce__``
returns ``exec``): in a checkpoint's own pickle, in its env snapshot, in an SB3 model archive's
pickled "data" entry and in an SB3 replay buffer, and in a zoo model. ``evaluate``, ``render``,
``train --resume``, ``zoo add`` and ``evaluate --pretrained`` must refuse each in one line naming
the file, and the marker must never appear.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from pathlib import Path

import pytest
import torch

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.utils.io import atomic_torch_save, read_torch_header
from hpamoec.utils.safeload import NUMPY_GLOBALS, Allowed, UnsafeFileError, load_torch, restricted_loads

TINY = ["--preset", "cpu", "--steps", "48", "--num-envs", "2", "--seed", "0", "--checkpoint-every", "24",
        "--eval-every", "24", "--val-episodes", "1", "--env-set", "duration=5", "--set", "hidden_sizes=8",
        "--set", "batch_size=8", "--set", "buffer_size=64", "--set", "learning_starts=8", "--device", "cpu",
        "--no-progress"]
HPA = ["--set", "num_critics=2", "--set", "num_candidates=2"]


class Marker:
    """Unpickled, it runs ``exec`` and creates the file ``path``."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return exec, (f"open({self.path!r}, 'w').close()",)


def _trusted(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)  # the test's own files: trusted


def _save(state: dict, path: Path, like: Path) -> Path:
    """``state`` written as an hpamoec checkpoint, with the header of the real file ``like``."""
    return atomic_torch_save(state, path, header=read_torch_header(like))


def _evil_sb3_zip(model_zip: bytes, marker: Path) -> bytes:
    src, out = zipfile.ZipFile(io.BytesIO(model_zip)), io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "data":
                entries = json.loads(data)
                entries["lr_schedule"] = {":type:": "<class 'function'>",
                                          ":serialized:": base64.b64encode(pickle.dumps(Marker(marker))).decode()}
                data = json.dumps(entries).encode()
            dst.writestr(info.filename, data)
    return out.getvalue()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("safe")
    for method, extra in (("hpa-moec", HPA), ("sac-h", [])):
        assert main(["train", "--algo", method, *TINY, *extra, "--out", str(root / method)]) == 0
    return root


def _variants(runs: Path, tmp: Path, marker: Path) -> dict[str, tuple[str, Path]]:
    """``{kind: (method, malicious latest.pt-like file)}``."""
    hpa, sac = runs / "hpa-moec" / "checkpoints" / "latest.pt", runs / "sac-h" / "checkpoints" / "latest.pt"
    out = {}
    state = _trusted(hpa)
    out["checkpoint object"] = ("hpa-moec", _save({**state, "config": Marker(marker)}, tmp / "object.pt", hpa))
    out["env snapshot"] = ("hpa-moec", _save({**state, "env_pickle": pickle.dumps(Marker(marker))}, tmp / "env.pt", hpa))
    state = _trusted(sac)
    out["SB3 model archive"] = ("sac-h", _save({**state, "model_zip": _evil_sb3_zip(state["model_zip"], marker)},
                                               tmp / "sb3zip.pt", sac))
    out["SB3 replay buffer"] = ("sac-h", _save({**state, "replay_buffer": pickle.dumps(Marker(marker))},
                                               tmp / "replay.pt", sac))
    return out


KINDS = ("checkpoint object", "env snapshot", "SB3 model archive", "SB3 replay buffer")


def test_the_unpicklers_refuse_what_they_were_not_told_of(tmp_path):
    marker = tmp_path / "ran"
    blob = pickle.dumps({"a": Marker(marker)})
    with pytest.raises(UnsafeFileError, match=r"blob holds types that are not allowed \(builtins.exec\)"):
        restricted_loads(blob, Allowed(NUMPY_GLOBALS), "blob")
    buf = io.BytesIO()
    torch.save({"w": torch.ones(2), "x": Marker(marker)}, buf)
    buf.seek(0)
    with pytest.raises(UnsafeFileError, match=r"f.pt holds types that are not allowed \(builtins.exec\)"):
        load_torch(buf, name="f.pt")
    assert not marker.exists()
    # what is allowed still loads: a class only from the packages named, a function only by name
    import numpy as np

    arr = np.arange(3, dtype=np.float32)
    assert (restricted_loads(pickle.dumps(arr), Allowed(NUMPY_GLOBALS), "a") == arr).all()
    with pytest.raises(UnsafeFileError, match="numpy.save"):
        restricted_loads(pickle.dumps(np.save), Allowed(NUMPY_GLOBALS, ("numpy",)), "b")  # a function, not a class
    from collections import OrderedDict

    with pytest.raises(UnsafeFileError, match="collections.OrderedDict"):  # a class, but not in the packages
        restricted_loads(pickle.dumps(OrderedDict()), Allowed(NUMPY_GLOBALS, ("hpamoec.envs",)), "c")


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_a_malicious_checkpoint_is_refused_by_evaluate_render_and_resume(runs, tmp_path, capsys, kind):
    marker = tmp_path / "ran"
    method, evil = _variants(runs, tmp_path, marker)[kind]
    capsys.readouterr()
    assert main(["evaluate", str(evil), "--episodes", "1", "--num-envs", "1", "--no-progress"]) == 2
    one_line_error(capsys, str(evil), "not allowed", "could run code")
    assert main(["render", str(evil), "--seconds", "1", "--out", str(tmp_path / "e.gif")]) == 2
    one_line_error(capsys, str(evil), "not allowed")
    run = tmp_path / "run"  # a copy of the run whose latest.pt is the malicious file
    import shutil

    shutil.copytree(runs / method, run, ignore=shutil.ignore_patterns(".hpamoec.lock"))
    shutil.copy(evil, run / "checkpoints" / "latest.pt")
    assert main(["train", "--resume", "--out", str(run), "--steps", "96", "--no-progress"]) == 2
    one_line_error(capsys, str(run / "checkpoints" / "latest.pt"), "not allowed")
    assert not marker.exists()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ("checkpoint object", "SB3 model archive"))
def test_a_malicious_zoo_model_is_refused_by_zoo_add_and_pretrained(runs, tmp_path, capsys, monkeypatch, kind):
    from hpamoec.agents import pretrained
    from hpamoec.agents.pretrained import sha256_of

    marker = tmp_path / "ran"
    method, evil = _variants(runs, tmp_path, marker)[kind]
    run = tmp_path / "run"
    import shutil

    shutil.copytree(runs / method, run, ignore=shutil.ignore_patterns(".hpamoec.lock"))
    best = _trusted(run / "checkpoints" / "best.pt")
    best = {**best, "config": Marker(marker)} if kind == "checkpoint object" else \
        {**best, "model_zip": _evil_sb3_zip(best["model_zip"], marker)}
    _save(best, run / "checkpoints" / "best.pt", run / "checkpoints" / "best.pt")
    zoo = tmp_path / "zoo"
    capsys.readouterr()
    assert main(["zoo", "add", str(run), "--commit", "0123abc", "--sweep", "x", "--zoo-dir", str(zoo)]) == 2
    one_line_error(capsys, "not allowed")
    assert not (zoo / f"{method}.pt").exists()
    # a zoo whose model file is malicious (and matches its card): --pretrained refuses it
    zoo.mkdir(exist_ok=True)
    model = _save(best, zoo / f"{method}.pt", run / "checkpoints" / "best.pt")
    card = json.loads((pretrained.ZOO_DIR / f"{method}.json").read_text())
    card.update(file=model.name, bytes=model.stat().st_size, sha256=sha256_of(model))
    (zoo / f"{method}.json").write_text(json.dumps(card))
    monkeypatch.setattr(pretrained, "ZOO_DIR", zoo)
    assert main(["evaluate", "--pretrained", method, "--episodes", "1", "--num-envs", "1", "--no-progress"]) == 2
    one_line_error(capsys, str(model), "not allowed")
    assert not marker.exists()

"""The model zoo (docs/zoo.md): ``hpamoec zoo add`` strips a sweep run's best checkpoint and writes
its card from the run's own files; ``load_pretrained`` / ``--pretrained`` load it and refuse bad
input in one line. The models that really ship are tested in tests/agents/test_shipped_models.py."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pandas as pd
import pytest
import torch

from _cli import one_line_error
from hpamoec.agents.pretrained import load_pretrained, model_card, pretrained_checkpoint, pretrained_methods
from hpamoec.agents.registry import load_agent
from hpamoec.cli import main
from hpamoec.experiments.zoo import add_model

TINY = ["--num-envs", "2", "--episodes", "2", "--env-set", "duration=5", "--eval-num-envs", "2",
        "--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set", "learning_starts=8",
        "--set", "hpa-moec:num_critics=2", "--set", "hpa-moec:num_candidates=2", "--device", "cpu", "--workers", "1"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("zoo") / "sw"
    args = ["sweep", "--methods", "hpa-moec,sac-h", "--seeds", "0", "--steps", "48", "--preset", "cpu",
            "--eval-every", "24", "--val-episodes", "2", *TINY, "--out", str(out)]
    assert main(args) == 0
    return out


@pytest.fixture(scope="module")
def zoo(sweep, tmp_path_factory):
    folder = tmp_path_factory.mktemp("zoo") / "models"
    for m in ("hpa-moec", "sac-h"):
        add_model(sweep / m / "seed0", "0123abc", "results/tiny", folder)
    return folder


def test_a_card_is_the_runs_own_numbers(sweep, zoo):
    assert pretrained_methods(zoo) == ["hpa-moec", "sac-h"]
    for m in ("hpa-moec", "sac-h"):
        run = sweep / m / "seed0"
        card = model_card(m, zoo)
        config = json.loads((run / "config.json").read_text())
        assert (card["method"], card["recipe"], card["preset"], card["steps"], card["seed"]) == \
            (m, "paper", "cpu", 48, 0)
        assert card["trained_by"] == {"commit": "0123abc", "sweep": "results/tiny", "run": f"{m}/seed0"}
        assert card["obs_shape"] == [42] and config["train"]["eval_every"] == 24
        sim = json.loads((run / "eval" / "sim_best.json").read_text())
        assert card["best_step"] == sim["num_timesteps"] and card["test"]["sim"]["AS"] == sim["summary"]["AS"]
        assert card["test"]["sim"]["episodes"] == 2 and "highd" not in card["test"]  # the sweep tested sim only
        progress = pd.read_csv(run / "progress.csv")
        chosen = progress[progress["val/best_step"] == card["best_step"]].iloc[0]  # the validation that chose it
        assert card["validation"]["return_base"] == pytest.approx(float(chosen["val/return_base"]))
        assert card["bytes"] == (zoo / f"{m}.pt").stat().st_size


def _parts(action):
    """An action as a list of arrays (HPA family: (option, params); SB3: one array)."""
    return [np.asarray(p) for p in action] if isinstance(action, tuple) else [np.asarray(action)]


def test_a_shipped_model_holds_only_networks_and_predicts_as_the_best_checkpoint(sweep, zoo):
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 42)).astype(np.float32)
    for m in ("hpa-moec", "sac-h"):
        state = torch.load(zoo / f"{m}.pt", map_location="cpu", weights_only=False)
        assert not {"buffer", "optimizers", "rng"} & set(state)
        if "model_zip" in state:  # SB3: every optimiser's state emptied, the networks kept
            with zipfile.ZipFile(io.BytesIO(state["model_zip"])) as zf:
                for name in (n for n in zf.namelist() if n.endswith("optimizer.pth")):
                    assert torch.load(io.BytesIO(zf.read(name)), weights_only=False)["state"] == {}
        best = load_agent(sweep / m / "seed0" / "checkpoints" / "best.pt", device="cpu")
        shipped = load_pretrained(m, device="cpu", zoo_dir=zoo)
        for got, want in zip(_parts(shipped.predict(obs)[0]), _parts(best.predict(obs)[0]), strict=True):
            np.testing.assert_array_equal(got, want)
        assert shipped.env_config == best.env_config
    assert (zoo / "sac-h.pt").stat().st_size < (sweep / "sac-h" / "seed0" / "checkpoints" / "best.pt").stat().st_size


def test_bad_input_is_one_clear_line(zoo, tmp_path):
    with pytest.raises(ValueError, match="unknown pretrained model 'nope': the zoo ships hpa-moec, sac-h"):
        model_card("nope", zoo)
    with pytest.raises(ValueError, match=r"no pretrained dqn in this install \(.*dqn.json is missing\)"):
        model_card("dqn", zoo)
    with pytest.raises(ValueError, match="'rule' is not trained"):
        model_card("rule", zoo)
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in zoo.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    (bad / "sac-h.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"sac-h.json: damaged model card"):
        load_pretrained("sac-h", zoo_dir=bad)
    data = bytearray((bad / "hpa-moec.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (bad / "hpa-moec.pt").write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"hpa-moec.pt: damaged model file \(its size or SHA-256 differs"):
        pretrained_checkpoint("hpa-moec", bad)
    (bad / "hpa-moec.pt").unlink()
    with pytest.raises(ValueError, match=r"hpa-moec.pt: the model file of pretrained hpa-moec is missing"):
        load_pretrained("hpa-moec", zoo_dir=bad)
    # an env whose observations mean something else: refused, naming the key
    from hpamoec.envs import HighwayVectorEnv

    agent = load_pretrained("hpa-moec", zoo_dir=zoo)
    same = HighwayVectorEnv(2, config=agent.env_config, seed=0)
    assert load_pretrained("hpa-moec", env=same, zoo_dir=zoo) is not None
    other = HighwayVectorEnv(2, config={**agent.env_config, "observation": {"front_range": 100.0, "rear_range": 80.0}},
                             seed=0)
    with pytest.raises(ValueError, match=r"observation layout differs .*observation.front_range: 100.0 != the model's 160.0"):
        load_pretrained("hpa-moec", env=other, zoo_dir=zoo)


def test_a_best_checkpoint_newer_than_its_tests_is_refused(sweep, tmp_path):
    """best.pt moved on (a run resumed to a larger budget after its tests): the card would pair new
    weights with old numbers, so zoo add refuses, naming the JSON and both steps."""
    import shutil

    run = tmp_path / "seed0"
    shutil.copytree(sweep / "sac-h" / "seed0", run)
    info = json.loads((run / "eval" / "sim_best.json").read_text())
    step = int(info["num_timesteps"])
    (run / "eval" / "sim_best.json").write_text(json.dumps({**info, "num_timesteps": step - 24}))
    with pytest.raises(ValueError, match=rf"sim_best.json: tests the best checkpoint of step {step - 24:,}, but "
                                         rf"checkpoints/best.pt is of step {step:,}; test it again"):
        add_model(run, "0123abc", "results/tiny", tmp_path / "models")
    assert list((tmp_path / "models").iterdir()) == []  # nothing half-shipped


def test_the_cli_refuses_in_one_line(capsys):
    assert main(["evaluate", "--pretrained", "nope", "--episodes", "1"]) == 2
    one_line_error(capsys, "unknown pretrained model 'nope'")
    assert main(["evaluate", "some/run", "--pretrained", "hpa-moec"]) == 2
    one_line_error(capsys, "not both")
    assert main(["render", "--pretrained", "nope", "--out", "x.gif"]) == 2
    one_line_error(capsys, "unknown pretrained model 'nope'")
    assert main(["zoo", "add", "nowhere", "--commit", "xyz", "--sweep", "s"]) == 2
    one_line_error(capsys, "--commit 'xyz'")


def test_env_set_that_changes_a_shipped_models_observation_layout_is_refused(tmp_path, capsys):
    """The CLI builds the env from the model's own config plus --env-set: a key of the observation
    layout refuses (docs/zoo.md); traffic keys do not."""
    for argv in (["evaluate", "--pretrained", "hpa-moec", "--episodes", "1"],
                 ["render", "--pretrained", "hpa-moec", "--out", str(tmp_path / "x.gif")]):
        assert main([*argv, "--env-set", "observation.front_range=100"]) == 2
        one_line_error(capsys, "--pretrained hpa-moec: --env-set changes the observation layout",
                       "observation.front_range: 100")
    assert not list(tmp_path.iterdir())
    out = tmp_path / "ok.csv"
    assert main(["evaluate", "--pretrained", "hpa-moec", "--episodes", "1", "--num-envs", "1", "--env-set", "duration=5",
                 "--out", str(out), "--no-progress"]) == 0
    assert out.exists() and "observation layout" not in capsys.readouterr().err


def test_an_own_checkpoint_under_another_layout_is_evaluated_with_a_note(tmp_path, capsys):
    from hpamoec.agents.pretrained import pretrained_checkpoint

    out = tmp_path / "e.csv"
    assert main(["evaluate", str(pretrained_checkpoint("hpa-moec")), "--episodes", "1", "--num-envs", "1",
                 "--env-set", "duration=5", "--env-set", "speed_limit=20", "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "hpamoec evaluate: note: --env-set changes the observation layout" in err and "speed_limit: 20" in err
    assert out.exists()


def test_an_sb3_model_without_stable_baselines3_is_one_line(zoo, monkeypatch):
    import hpamoec.agents.registry as registry

    def no_sb3(*args, **kwargs):
        raise ModuleNotFoundError("No module named 'stable_baselines3'")

    monkeypatch.setattr(registry, "load_agent", no_sb3)
    with pytest.raises(ValueError, match=r"pretrained sac-h needs Stable-Baselines3, the baselines extra "
                                         r'\(pip install -e "\.\[baselines\]" from the hpamoec checkout\)'):
        load_pretrained("sac-h", zoo_dir=zoo)

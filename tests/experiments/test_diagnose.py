"""`hpamoec diagnose` (experiments/diagnose.py): the post-hoc option and saturation diagnostics of a
sweep's HPA-family checkpoints write the committed CSVs' columns, measure what they say, and refuse
bad input in one line before writing anything."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import torch

from _cli import TINY_SWEEP, one_line_error
from hpamoec.cli import main

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = {"options": ["results/full200k/diagnostics/option_usage.csv",
                         "results/critic-lr-1e-3-50k/option_usage.csv"],
             "saturation": ["results/full200k/diagnostics/critic_saturation.csv",
                            "results/critic-lr-1e-3-50k/critic_saturation.csv"]}
# the tiny sweep trains 48 transitions and keeps step checkpoints at 24 and 48
TINY = ["--seeds", "0", "--final", "48", "--steps", "24"]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("diag") / "sw"
    assert main(["sweep", "--methods", "hpa-moec", "--seeds", "0", "--steps", "48", "--preset", "cpu", *TINY_SWEEP,
                 "--checkpoint-every", "24", "--out", str(out)]) == 0
    return out


def _diagnose(sweep_dir: Path, what: str, csv: Path) -> pd.DataFrame:
    assert main(["diagnose", str(sweep_dir), "--what", what, *TINY, "--out", str(csv)]) == 0
    header = csv.read_text().splitlines()[0]
    for committed in COMMITTED[what]:  # the committed CSVs are what this command writes
        assert (ROOT / committed).read_text().splitlines()[0] == header, committed
    table = pd.read_csv(csv)
    assert list(table[["method", "seed", "step"]].itertuples(index=False, name=None)) == [("hpa-moec", 0, 24),
                                                                                          ("hpa-moec", 0, 48)]
    return table


def test_options_shares_and_parameters(sweep_dir, tmp_path):
    table = _diagnose(sweep_dir, "options", tmp_path / "options.csv")
    shares = table[["share_LLC", "share_LK", "share_RLC"]]
    assert ((shares >= 0) & (shares <= 1)).all().all()
    assert (shares.sum(axis=1) - 1).abs().max() < 1e-3  # 4 significant digits each
    assert (table["top_option_share"] == shares.max(axis=1)).all()
    assert (table[["a_l_std", "a_acc_std"]] >= 0).all().all()
    assert ((table[["a_l_mean", "a_acc_mean"]].abs()) <= 1).all().all()  # normalised parameters


def test_saturation_measures_the_checkpoints_first_critic_layer(sweep_dir, tmp_path):
    table = _diagnose(sweep_dir, "saturation", tmp_path / "saturation.csv")
    checkpoints = sweep_dir / "hpa-moec" / "seed0" / "checkpoints"
    for step, name in ((24, "step_00000024.pt"), (48, "latest.pt")):
        w0 = torch.load(checkpoints / name, map_location="cpu", weights_only=False)["critic"]["net.weights.0"]
        row = table[table["step"] == step].iloc[0]
        assert row["w0_abs_mean"] == pytest.approx(float(w0.abs().mean()), rel=1e-3), step
        # a unit saturated on one side for every state has every one of its inputs saturated
        assert 0 <= row["constant_units"] <= row["saturated"] <= 1 and row["q_state_std"] > 0
    assert table["w0_abs_mean"].iloc[0] != table["w0_abs_mean"].iloc[1]  # two checkpoints, not one read twice


def test_bad_input_is_one_line_naming_the_path_or_flag(sweep_dir, tmp_path, capsys):
    out = tmp_path / "d.csv"
    cases = [
        (["diagnose", str(tmp_path / "nope"), "--what", "options", *TINY], ("no sweep folder at", "nope")),
        (["diagnose", str(sweep_dir), "--what", "usage", *TINY], ("--what 'usage'", "options, saturation")),
        (["diagnose", str(sweep_dir), "--what", "options", "--seeds", "5", "--final", "48"],
         ("no run of the HPA family", "--seeds 5", "hpa-moec (seeds 0)")),
        (["diagnose", str(sweep_dir), "--what", "options", "--seeds", "0"],  # --final defaults to 200000
         ("hpa-moec/seed0", "done.json records 48 transitions", "--final 200000")),
        (["diagnose", str(sweep_dir), "--what", "saturation", "--seeds", "0", "--final", "48", "--steps", "12"],
         ("step_00000012.pt: no such checkpoint", "--steps", "keeps steps: 24, 48")),
        (["diagnose", str(sweep_dir), "--what", "options", *TINY[:4], "--steps", "50000,20000"],
         ("--steps '50000,20000'", "sorted and unique")),
    ]
    (tmp_path / "other" / "sac-h" / "seed0").mkdir(parents=True)  # a sweep folder without the HPA family
    cases.append((["diagnose", str(tmp_path / "other"), "--what", "options"], ("no run of the HPA family",
                                                                              "sac-h (seeds 0)")))
    for argv, needles in cases:
        assert main([*argv, "--out", str(out)]) == 2, argv
        one_line_error(capsys, "hpamoec diagnose: error:", *needles)
        assert not out.exists()

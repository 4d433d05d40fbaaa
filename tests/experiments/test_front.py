"""`hpamoec front`: the Pareto front over omega, end to end on a tiny budget, and its
indicators against hand computations.

Tiny settings (200 transitions, B = 4, 10 s episodes, 3 test episodes, 2 omegas, 2 seeds): the
end-to-end test checks the plumbing and arithmetic, not learning.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.experiments import front as fr
from hpamoec.experiments import pareto

OMEGAS = (0.2, 0.8)
SEEDS = (0, 1)
METHODS = ("hpa-moec", "hpa", "sac-h")
ARGS = ["--methods", ",".join(METHODS), "--seeds", "0-1", "--omegas", "0.8,0.2", "--steps", "200",
        "--num-envs", "4", "--episodes", "3", "--eval-num-envs", "3", "--env-set", "duration=10",
        "--set", "learning_starts=64", "--set", "batch_size=32", "--set", "log_interval=50",
        "--checkpoint-every", "100", "--no-progress"]


def hv_2d(points, ref) -> float:
    """The 2-D hypervolume by hand (both objectives maximised): sweep the points by the first
    objective, descending, adding each one's strip above the best second objective so far."""
    hv, best = 0.0, ref[1]
    for x, y in sorted(((float(a), float(b)) for a, b in points), key=lambda p: -p[0]):
        if x > ref[0] and y > best:
            hv += (x - ref[0]) * (y - best)
            best = y
    return hv


def eu_by_hand(points) -> float:
    return float(np.mean([max(w * a + (1 - w) * b for a, b in points) for w in np.linspace(0, 1, 101)]))


@pytest.fixture(scope="module")
def fronted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("front") / "f"
    assert main(["front", "--out", str(out), *ARGS]) == 0
    return out


# ---------------------------------------------------------------------------------------------
# the indicators
# ---------------------------------------------------------------------------------------------
def test_hypervolume_is_pymoos_and_matches_the_2d_formula():
    pts = np.array([[3.0, 1.0], [2.0, 2.0], [1.0, 3.0]])
    # 3 * 1 + 2 * (2 - 1) + 1 * (3 - 2) = 6
    assert pareto.hypervolume(pts, (0.0, 0.0)) == pytest.approx(6.0) == pytest.approx(hv_2d(pts, (0.0, 0.0)))
    # another reference point, a dominated point and one that does not dominate the reference
    more = np.vstack([pts, [[1.5, 1.5], [4.0, 0.2]]])
    for ref in ((0.5, 0.5), (1.0, 0.0), (-1.0, -2.0)):
        assert pareto.hypervolume(more, ref) == pytest.approx(hv_2d(more, ref))
    assert pareto.hypervolume(pts, (5.0, 5.0)) == 0.0
    assert list(pareto.non_dominated(more)) == [0, 1, 2, 4]  # (1.5, 1.5) is dominated by (2, 2)


def test_expected_utility():
    pts = np.array([[3.0, 1.0], [2.0, 2.0], [1.0, 3.0]])
    assert pareto.expected_utility(pts) == pytest.approx(eu_by_hand(pts))
    # one point: EU is the mean over uniform w of w a + (1 - w) b = (a + b) / 2
    assert pareto.expected_utility(np.array([[4.0, 2.0]])) == pytest.approx(3.0)


def test_omega_grid_and_refusals(tmp_path, capsys):
    assert fr.DEFAULT_OMEGAS == (0.1, 0.2333, 0.3667, 0.4, 0.5, 0.6333, 0.7667, 0.9)
    assert fr.parse_omegas("0.9, 0.1,0.4") == [0.1, 0.4, 0.9]
    assert fr.weights_of(0.2333) == [0.2333, 0.7667] and fr.omega_name(0.4) == "w0.4000"
    for bad, msg in (("0.1,1.2", "outside"), ("a", "not a number"), ("0.4,0.40001", "twice"), (",", "no value")):
        with pytest.raises(ValueError, match=msg):
            fr.parse_omegas(bad)
    base = ["front", "--out", str(tmp_path / "x"), "--steps", "10"]
    for extra, msg in ((["--set", "omega=0.5,0.5"], "--set omega"),
                       (["--env-set", "reward.weights=[0.5,0.5]"], "reward.weights"),
                       (["--env-set", "reward.normalize=false"], "--ref-point"),
                       (["--methods", "rule"], "does not learn"),
                       (["--set", "nope=1"], "nope"),
                       (["--ref-point", "0"], "--ref-point")):
        assert main([*base, *extra]) == 2, extra
        one_line_error(capsys, msg)  # refused by its own check, not by another one
    assert not (tmp_path / "x").exists()  # refused before anything was written
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["front", "--out", str(mine), "--steps", "10"]) == 2
    err = capsys.readouterr().err
    assert "is not a front folder (no front.json)" in err and "notes.txt" in err
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]  # a folder of other files is left alone
    with pytest.raises(FileNotFoundError, match="front.json"):
        fr.make_report(tmp_path)
    from hpamoec.experiments.train import train_population

    with pytest.raises(ValueError, match="one member env override per seed"):
        train_population("hpa-moec", [0], [tmp_path / "a"], preset="cpu", member_env_overrides=[{}, {}])


# ---------------------------------------------------------------------------------------------
# end to end
# ---------------------------------------------------------------------------------------------
def test_front_folders_points_and_report(fronted):
    out = fronted
    settings = json.loads((out / "front.json").read_text())
    assert settings["omegas"] == list(OMEGAS) and settings["seeds"] == list(SEEDS) and settings["ref_point"] == [0, 0]
    points = pd.read_csv(out / "report" / "points.csv")
    assert len(points) == len(METHODS) * len(OMEGAS) * len(SEEDS)
    for m in METHODS:
        for w in OMEGAS:
            for s in SEEDS:
                run = out / m / fr.omega_name(w) / f"seed{s}"
                cfg = json.loads((run / "config.json").read_text())
                assert cfg["method"] == m and cfg["env_config"]["reward"]["weights"] == pytest.approx([w, 1 - w])
                if m != "sac-h":  # the agent's omega is the env's weights (one setting)
                    assert cfg["agent"]["omega"] == pytest.approx([w, 1 - w])
                done = json.loads((run / "done.json").read_text())
                assert done["num_timesteps"] >= 200 and done["members"] == (1 if m == "sac-h" else len(OMEGAS))
                # validation is on by default (once, at the end: 200 < 10,000), under the paper's recipe
                assert (cfg["train"]["recipe"], cfg["train"]["eval_every"]) == ("paper", 10_000)
                assert (run / "checkpoints" / "best.pt").is_file()
                eps = pd.read_csv(run / "eval" / "sim.csv")
                assert list(eps["seed"]) == [fr.DEFAULT_EVAL_SEED + k for k in range(3)]  # the same test episodes
                row = points[(points.method == m) & np.isclose(points.omega_safe, w) & (points.seed == s)]
                assert len(row) == 1
                row = row.iloc[0]
                assert row["R_safe"] == pytest.approx(eps["return_safe"].mean())
                assert row["R_gen"] == pytest.approx(eps["return_gen"].mean())
                assert row["AS"] == pytest.approx(eps["AS"].mean()) and row["VA"] == pytest.approx(eps["VA"].mean())
                unsafe = np.maximum(eps["collision"], eps["offroad"]).sum()
                assert row["CR_step"] == pytest.approx(100 * unsafe / eps["steps"].sum())
                assert row["CR_episode"] == pytest.approx(eps["CR_episode"].mean())
    # every run's training episodes are scored with its own omega (the population's members, too)
    for m in METHODS:
        for w in OMEGAS:
            ep = pd.read_csv(out / m / fr.omega_name(w) / "seed0" / "episodes.csv")
            assert len(ep) > 3
            np.testing.assert_allclose(ep["return_total"], w * ep["return_0"] + (1 - w) * ep["return_1"], rtol=1e-5,
                                       atol=1e-5)

    ind = pd.read_csv(out / "report" / "indicators.csv")
    nd = pd.read_csv(out / "report" / "nondominated.csv", dtype={"seed": str})
    for m in METHODS:
        g = points[points.method == m]
        hv = [hv_2d(gs[["R_safe", "R_gen"]].to_numpy(), (0.0, 0.0)) for _, gs in g.groupby("seed")]
        eu = [eu_by_hand(gs[["R_safe", "R_gen"]].to_numpy()) for _, gs in g.groupby("seed")]
        for key, vals in (("hypervolume", hv), ("expected_utility", eu)):
            r = ind[(ind.method == m) & (ind.indicator == key)].iloc[0]
            assert r["mean"] == pytest.approx(np.mean(vals)) and r["seeds"] == 2
            assert [float(v) for v in r["per_seed"].split()] == pytest.approx(vals, rel=1e-5)
            assert min(vals) - 1e-9 <= r["ci_lo"] <= r["mean"] <= r["ci_hi"] <= max(vals) + 1e-9
        for s in ("0", "1", "mean"):
            pts = (g[g.seed == int(s)] if s != "mean" else g.groupby("omega_safe")[["R_safe", "R_gen"]].mean())
            pts = pts[["R_safe", "R_gen"]].to_numpy()
            want = {tuple(np.round(p, 9)) for p in pts if not any((q >= p).all() and (q > p).any() for q in pts)}
            got = nd[(nd.method == m) & (nd.seed == s)][["R_safe", "R_gen"]].to_numpy()
            assert {tuple(np.round(p, 9)) for p in got} == want
    md = (out / "report" / "front.md").read_text()
    assert "reference point (0.0, 0.0)" in md and "U[0, 1]" in md and "| HPA-MoEC | hypervolume |" in md
    img = Image.open(out / "report" / "front.png")
    assert img.size[0] > 800 and img.size[1] > 300


def test_front_resumes_skips_and_reports_again(fronted, capsys):
    out = fronted
    runs = [out / m / fr.omega_name(w) / f"seed{s}" for m in METHODS for w in OMEGAS for s in SEEDS]
    stamps = {r: (r / "done.json").stat().st_mtime_ns for r in runs}
    # an interrupted population member and SB3 run (a checkpoint, no done.json), a lost evaluation
    redo = [out / "hpa-moec" / "w0.2000" / "seed1", out / "sac-h" / "w0.8000" / "seed0"]
    for r in redo:
        (r / "done.json").unlink()
    (out / "hpa" / "w0.8000" / "seed0" / "eval" / "sim.json").unlink()
    capsys.readouterr()
    assert main(["front", "--out", str(out), *ARGS]) == 0
    text = capsys.readouterr().out
    assert "hpa-moec/seed1: resuming w0.2000 from step 200 as one population" in text
    assert "sac-h/w0.8000/seed0: resuming" in text
    assert "2 runs trained, 1 evaluated" in text
    for r in runs:
        assert (r / "done.json").exists()
        if r not in redo:
            assert (r / "done.json").stat().st_mtime_ns == stamps[r]
    # a different budget into the same folder is refused; the report alone needs no --steps
    assert main(["front", "--out", str(out), *[a if a != "200" else "300" for a in ARGS]]) == 2
    assert "other settings" in capsys.readouterr().err
    assert main(["front", "--report", "--out", str(out), "--ref-point=-1,-1"]) == 0
    assert json.loads((out / "report" / "report.json").read_text())["ref_point"] == [-1.0, -1.0]
    # a member's folder is an ordinary run folder: hpamoec evaluate works on it
    assert main(["evaluate", str(redo[0]), "--episodes", "1", "--out", str(out / "one.csv"), "--no-progress"]) == 0
    assert math.isfinite(pd.read_csv(out / "one.csv")["return_safe"].iloc[0])


def test_front_trains_under_a_recipe_with_validation_and_keeps_both_in_its_identity(tmp_path, capsys):
    out = tmp_path / "f"
    args = ["--methods", "hpa-moec", "--seeds", "0", "--omegas", "0.8,0.2", "--steps", "96", "--num-envs", "4",
            "--episodes", "2", "--eval-num-envs", "2", "--env-set", "duration=5", "--set", "learning_starts=16",
            "--set", "batch_size=8", "--set", "num_critics=2", "--set", "hidden_sizes=8", "--no-progress",
            "--recipe", "authors", "--eval-every", "48", "--val-episodes", "2"]
    assert main(["front", "--out", str(out), *args]) == 0
    settings = json.loads((out / "front.json").read_text())
    assert (settings["recipe"], settings["eval_every"], settings["val_episodes"]) == ("authors", 48, 2)
    for w in (0.2, 0.8):
        run = out / "hpa-moec" / fr.omega_name(w) / "seed0"
        cfg = json.loads((run / "config.json").read_text())
        assert (cfg["agent"]["recipe"], cfg["agent"]["critic_lr"], cfg["agent"]["activation"]) == \
            ("authors", 1e-4, "leaky_relu")
        progress = pd.read_csv(run / "progress.csv")
        assert progress["val/return_base"].notna().sum() == 2  # at 48 and at the end (96)
        assert (run / "checkpoints" / "best.pt").is_file()
    capsys.readouterr()
    assert main(["front", "--out", str(out), *args[:-6], "--recipe", "paper", "--eval-every", "48"]) == 2
    assert "recipe" in capsys.readouterr().err


def test_report_out_regenerates_a_committed_front_elsewhere(tmp_path, capsys, monkeypatch):
    """`front --report --out OUT --report-out DIR`, as `report --out`: the committed front's report
    regenerated into DIR (docs/results.md's command, from the repository root) equals the committed
    one, and OUT is left as it was."""
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    committed = Path("results") / "front50k"
    before = {p: p.read_bytes() for p in committed.rglob("*") if p.is_file()}
    assert main(["front", "--report", "--out", str(committed), "--report-out", str(tmp_path / "rep")]) == 0
    assert f"wrote {tmp_path / 'rep' / 'points.csv'}" in capsys.readouterr().out
    for name in ("points.csv", "nondominated.csv", "indicators.csv", "comparisons.csv", "front.md", "report.json"):
        assert (tmp_path / "rep" / name).read_bytes() == (committed / "report" / name).read_bytes(), name
    assert {p: p.read_bytes() for p in committed.rglob("*") if p.is_file()} == before
    (tmp_path / "file").write_text("")
    assert main(["front", "--report", "--out", str(committed), "--report-out", str(tmp_path / "file")]) == 2
    assert "--report-out" in capsys.readouterr().err


def test_compare_methods_pairs_the_seeds():
    import pandas as pd
    from scipy.stats import t as student_t

    pts = pd.DataFrame({"method": ["a", "a", "b", "b"], "seed": [0, 1, 0, 1], "R_safe": [2.0, 4.0, 1.0, 2.0],
                        "R_gen": [3.0, 1.0, 1.0, 1.0]})
    comp = pareto.compare_methods(pts, (0.0, 0.0))
    hv = comp[comp["indicator"] == "hypervolume"].iloc[0]
    assert (hv["method"], hv["other"], hv["seeds"]) == ("a", "b", 2)
    # one point per seed: HV = R_safe * R_gen above (0, 0): a 6, 4; b 1, 2 -> differences 5, 2
    half = student_t.ppf(0.975, 1) * np.std([5.0, 2.0], ddof=1) / np.sqrt(2)
    assert hv["delta"] == pytest.approx(3.5)
    assert (hv["ci_lo"], hv["ci_hi"]) == (pytest.approx(3.5 - half), pytest.approx(3.5 + half))
    eu = comp[comp["indicator"] == "expected_utility"].iloc[0]  # one point: EU = (R_safe + R_gen) / 2
    assert eu["delta"] == pytest.approx(np.mean([2.5 - 1.0, 2.5 - 1.5]))


def test_a_call_without_ref_point_keeps_the_folders(tmp_path, capsys):
    """front.json's hypervolume reference point is a choice of the folder: resuming or extending the
    front without --ref-point keeps it (it used to be reset to the default 0,0); a new one given is
    taken, with a note."""
    new = {"methods": ["hpa-moec"], "seeds": [0], "omegas": [0.5], "steps": 10, "preset": "cpu",
           "recipe": "paper", "eval_every": 0, "val_episodes": 20, "num_envs": 2, "episodes": 2,
           "eval_seed": 1_000_000, "eval_num_envs": 2, "overrides": {}, "env_overrides": {},
           "checkpoint_every": None, "device": "cpu", "engine": "ours", "created": "now"}
    assert fr._merge_settings(tmp_path, {**new, "ref_point": None})["ref_point"] == [0.0, 0.0]
    assert fr._merge_settings(tmp_path, {**new, "ref_point": [-1.0, -1.0]})["ref_point"] == [-1.0, -1.0]
    assert "reference point changes from [0.0, 0.0] to [-1.0, -1.0]" in capsys.readouterr().out
    assert fr._merge_settings(tmp_path, {**new, "seeds": [1], "ref_point": None})["ref_point"] == [-1.0, -1.0]
    saved = fr.load_settings(tmp_path)
    assert saved["ref_point"] == [-1.0, -1.0] and saved["seeds"] == [0, 1]
    assert "changes" not in capsys.readouterr().out


def test_report_only_refuses_the_flags_it_would_ignore(tmp_path, capsys):
    out = tmp_path / "f"
    assert main(["front", "--report", "--out", str(out), "--seeds", "0", "--set", "batch_size=8", "--steps", "10"]) == 2
    one_line_error(capsys, f"--report writes the report of every run in {out}'s front.json and trains nothing, so "
                           "--seeds, --steps, --set would be ignored")
    assert not out.exists()
    assert main(["front", "--report", "--out", str(out), "--ref-point=-1,-1"]) == 2  # reaches the report
    assert "has no front.json" in capsys.readouterr().err

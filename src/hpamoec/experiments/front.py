"""``hpamoec front``: the safety-efficiency trade-off as a Pareto front over omega
(docs/results.md, "Beyond the paper: the Pareto front over omega"; docs/experiments.md, "front").

For a grid of weights ``omega = (w, 1 - w)`` on ``(R_safe, R_gen)`` and a set of seeds, every
method trains one run per (omega, seed) and is evaluated on the same N seeded test episodes:

- the HPA-MoEC family (HPA-MoEC, and HPA, which scalarises R_base with omega before learning)
  trains **one population per seed** whose members differ in omega (agents/population.py,
  ``train_population(member_env_overrides=...)``);
- the other methods (SB3 SAC-H by default) train one process-local run per (omega, seed) on the
  same R_base: the env's ``reward.weights`` is their scalarisation. ``MethodSpec.resolve`` keeps
  an agent's omega and the env's ``reward.weights`` one setting, so the front sets only
  ``reward.weights`` and ``--set omega`` / ``--env-set reward.weights`` are refused here.

Layout of a front folder::

    OUT/
      front.json                               the settings (methods, seeds, omegas, steps, preset, ...)
      <method>/w<omega_safe>/seed<S>/          an ordinary run folder (``hpamoec evaluate`` works on it)
      <method>/w<omega_safe>/seed<S>/done.json written once training reached the step count
      <method>/w<omega_safe>/seed<S>/eval/sim.csv / .json   the N test episodes / their summary
      report/points.csv, nondominated.csv, indicators.csv, front.png, front.md, report.json

Re-running the same command resumes: finished runs are skipped, interrupted ones continue from
``checkpoints/latest.pt`` (a population's members grouped by their checkpoint's step), missing
evaluations are run. Runs execute one after another in this process; to use more cores, start
several ``hpamoec front`` calls on disjoint ``--methods`` / ``--seeds`` into the same OUT (each
run folder is claimed by one writer, utils/runlog.py) and finish with ``hpamoec front --report``.

The report: per (method, omega, seed) the mean per-episode returns R_safe and R_gen and the
paper's metrics (CR per step and per episode, AS, VA); per method and seed the non-dominated
set, the hypervolume (pymoo's HV indicator) above a stated reference point and the expected
utility over uniformly distributed weights; mean and bootstrap CI over seeds (experiments/pareto.py).
front.json follows the settings-folder protocol of sweep.json (experiments/runs.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments import runs
from hpamoec.experiments.cli_args import STEPS_ROUNDING, add_shared, refuse_flag_keys
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED
from hpamoec.experiments.pareto import EU_WEIGHTS, compare_methods, indicators, seed_indicators
from hpamoec.experiments.run_settings import every_run
from hpamoec.experiments.stats import BOOTSTRAP_SEED, CI_LEVEL, RESAMPLES
from hpamoec.utils.config import doc, merge_env_overrides, parse_env_overrides, parse_overrides
from hpamoec.utils.io import atomic_savefig
from hpamoec.utils.runlog import describe_diff, refuse_foreign_folder, settings_diff

FRONT_FILE = "front.json"
REPORT_DIR = "report"
DEFAULT_METHODS = ("hpa-moec", "hpa", "sac-h")
PAPER_OMEGA_SAFE = 0.4  # the paper's omega = (0.4, 0.6) (docs/paper-notes.md)
# 7 values from (0.1, 0.9) to (0.9, 0.1), rounded to 4 decimals (the folder names), plus the paper's
DEFAULT_OMEGAS = tuple(sorted({*(round(float(w), 4) for w in np.linspace(0.1, 0.9, 7)), PAPER_OMEGA_SAFE}))
DEFAULT_REF_POINT = (0.0, 0.0)  # (R_safe, R_gen) returns; the worst attainable with normalised rewards
# settings that define the runs' contents (a sweep's, and the agent overrides every method shares):
# a re-run into the same folder must agree on them
IDENTITY_KEYS = (*runs.IDENTITY_KEYS, "overrides")


# ---------------------------------------------------------------------------------------------
# the grid
# ---------------------------------------------------------------------------------------------
def parse_omegas(text: str | None) -> list[float]:
    """``"0.1,0.4,0.9"`` (omega_safe values; omega_gen = 1 - omega_safe) -> sorted, rounded to 4
    decimals; None or ``""``: :data:`DEFAULT_OMEGAS`."""
    if text is None or not str(text).strip():
        return list(DEFAULT_OMEGAS)
    out: list[float] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            w = float(part)
        except ValueError:
            raise ValueError(f"--omegas {text!r}: {part!r} is not a number (give omega_safe values in [0, 1], "
                             f"e.g. 0.1,0.4,0.9)") from None
        if not (math.isfinite(w) and 0.0 <= w <= 1.0):
            raise ValueError(f"--omegas {text!r}: {part} is outside [0, 1] (omega_safe; omega_gen = 1 - omega_safe)")
        out.append(round(w, 4))
    if not out:
        raise ValueError(f"--omegas {text!r}: no value given")
    if len(set(out)) != len(out):
        raise ValueError(f"--omegas {text!r}: a value is given twice (values are rounded to 4 decimals)")
    return sorted(out)


def omega_name(w: float) -> str:
    """The folder of omega_safe ``w``: ``w0.4000``."""
    return f"w{float(w):.4f}"


def weights_of(w: float) -> list[float]:
    """``[omega_safe, omega_gen]`` for omega_safe ``w`` (sums to 1)."""
    return [float(w), round(1.0 - float(w), 10)]


def run_dir_of(out: str | Path, method: str, w: float, seed: int) -> Path:
    return Path(out) / method / omega_name(w) / f"seed{int(seed)}"


def runs_of(settings: Mapping[str, Any]) -> list[tuple[str, float, int]]:
    return [(m, float(w), int(s)) for m in settings["methods"] for w in settings["omegas"] for s in settings["seeds"]]


# ---------------------------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrontConfig:
    """Everything one ``hpamoec front`` call is given (the CLI builds it with :meth:`from_args`)."""

    out: str = doc("Front folder OUT.", "")
    methods: tuple[str, ...] = doc("Learning methods, in METHODS order (HPA-MoEC family: one population per seed).",
                                   DEFAULT_METHODS)
    seeds: tuple[int, ...] = doc("Training seeds (at least 3 for an interval over seeds).", (0, 1, 2))
    omegas: tuple[float, ...] = doc("omega_safe values of the grid; omega = (w, 1 - w) on (R_safe, R_gen).",
                                    DEFAULT_OMEGAS)
    steps: int = doc("Training transitions per run, i.e. per population member (docs/results.md: 50,000).", 0)
    preset: str = doc(every_run("preset"), "cpu")
    recipe: str = doc("Training recipe of every method: 'paper' (its table) or 'authors' (docs/paper-notes.md, "
                      "'Training recipes').", "paper")
    eval_every: int = doc("Transitions between validations of every run (0: none; checkpoints/best.pt, "
                          "docs/experiments.md). The front's report uses the final checkpoint.", 10_000)
    val_episodes: int = doc(every_run("val_episodes"), 20)
    num_envs: int = doc(every_run("num_envs") + " (per population member)", 16)
    episodes: int = doc("Test episodes per run, the same seeded ones for all (paper: 200).", 200)
    eval_seed: int = doc("Test episode k starts from seed eval_seed + k.", DEFAULT_EVAL_SEED)
    eval_num_envs: int = doc("Roads stepped in parallel in evaluation (does not change results).", 16)
    overrides: Mapping[str, str] = doc("Agent config overrides for every method (--set; omega refused).", None)
    env_overrides: Mapping[str, Any] = doc("Env config overrides (--env-set; reward.weights refused).", None)
    checkpoint_every: int | None = doc(every_run("checkpoint_every"), None)
    device: str = doc(every_run("device"), "auto")
    engine: str = doc(every_run("engine"), "ours")
    ref_point: tuple[float, float] | None = doc(
        "Hypervolume reference point (R_safe, R_gen) in return units; None: (0, 0), the worst attainable "
        "returns with normalised rewards (required with reward.normalize = false).", None)
    report_dir: str | None = doc("Report folder (None: OUT/report).", None)
    progress: bool = doc("Progress: a bar on a terminal, plain lines into a file or pipe (utils/progress.py).", False)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "FrontConfig":
        from hpamoec.experiments.flags import parse_methods, parse_seeds

        methods = parse_methods(args.methods)
        refuse_flag_keys(parse_overrides(args.set_))
        return cls(out=args.out, methods=tuple(methods), seeds=tuple(parse_seeds(args.seeds)),
                   omegas=tuple(parse_omegas(args.omegas)), steps=args.steps or 0, preset=args.preset,
                   recipe=args.recipe, eval_every=args.eval_every, val_episodes=args.val_episodes,
                   num_envs=args.num_envs, episodes=args.episodes, eval_seed=args.eval_seed,
                   eval_num_envs=args.eval_num_envs, overrides=parse_overrides(args.set_),
                   env_overrides=parse_env_overrides(args.env_set), checkpoint_every=args.checkpoint_every,
                   device=args.device, engine=args.engine, ref_point=parse_ref_point(args.ref_point),
                   report_dir=args.report_out, progress=bool(args.progress))


def parse_ref_point(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in str(text).split(","))
    except ValueError:
        vals = ()
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--ref-point {text!r}: expected two finite numbers R_SAFE,R_GEN, e.g. 0,0")
    return vals  # type: ignore[return-value]


def _normalised(env_overrides: Mapping[str, Any]) -> bool:
    reward = env_overrides.get("reward")
    return not (isinstance(reward, dict) and reward.get("normalize") is False)


def _check(cfg: FrontConfig) -> None:
    if not cfg.out:
        raise ValueError("--out: no front folder given")
    from hpamoec.agents.resources import MAX_ROADS, MAX_STEPS
    from hpamoec.utils.config import require_at_least

    # every bound before front.json is written: a refused value must not leave a folder that holds it
    for flag, value, most in (("--steps", cfg.steps, MAX_STEPS), ("--episodes", cfg.episodes, None),
                              ("--num-envs", cfg.num_envs, MAX_ROADS), ("--eval-num-envs", cfg.eval_num_envs, MAX_ROADS)):
        require_at_least(flag, value, maximum=most)
    if cfg.eval_seed < 0:
        raise ValueError(f"--eval-seed must be >= 0, got {cfg.eval_seed}")
    from hpamoec.experiments.evaluate import check_test_apart_from_validation

    check_test_apart_from_validation(cfg.eval_seed, cfg.episodes, cfg.eval_every, cfg.val_episodes)
    from hpamoec.experiments.train import check_validation_flags

    check_validation_flags(cfg.eval_every, cfg.val_episodes)
    if cfg.checkpoint_every is not None and cfg.checkpoint_every < 0:
        raise ValueError(f"--checkpoint-every must be >= 0 (0 = only at the end of training), got {cfg.checkpoint_every}")
    if not cfg.methods:
        raise ValueError("--methods: no method given")
    if not cfg.omegas:
        raise ValueError("--omegas: no value given")
    for m in cfg.methods:
        spec = method_spec(m)
        if not spec.learns:
            raise ValueError(f"--methods: {m!r} does not learn, so it has no omega (the front trains methods on R_base "
                             f"or [R_safe, R_gen] weighted by omega)")
        if cfg.preset not in spec.presets:
            raise ValueError(f"--preset {cfg.preset!r} is not a preset of {m!r} (has {list(spec.presets)})")
    if "omega" in dict(cfg.overrides or {}):
        raise ValueError("--set omega: the front sets omega from --omegas; leave it out")
    env = dict(cfg.env_overrides or {})
    if isinstance(env.get("reward"), dict) and "weights" in env["reward"]:
        raise ValueError("--env-set reward.weights: the front sets the weights from --omegas; leave it out")
    if cfg.ref_point is None and not _normalised(env):
        raise ValueError("--env-set reward.normalize=false: the returns are then unbounded below, so give "
                         "--ref-point R_SAFE,R_GEN (the hypervolume's reference point)")
    # resolve every method once with the first omega: unknown keys and bad values fail before any run starts
    for m in cfg.methods:
        try:
            method_spec(m).resolve(cfg.preset, dict(cfg.overrides or {}),
                                   merge_env_overrides(env, {"reward": {"weights": weights_of(cfg.omegas[0])}}),
                                   cfg.recipe)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{m}: {exc}") from None


def _merge_settings(out: Path, new: dict[str, Any]) -> dict[str, Any]:
    """Write front.json; an existing one must agree on the identity keys (methods, seeds and
    omegas are merged, so a front can be extended)."""
    from hpamoec.utils.io import atomic_write_json

    path = out / FRONT_FILE
    if path.exists():
        old = {**runs.OLD_DEFAULTS, **load_settings(out)}
        diff = settings_diff(old, new, IDENTITY_KEYS)
        if diff:
            detail = describe_diff(diff)
            raise ValueError(f"{path} holds a front with other settings ({detail}); use another --out or repeat "
                             f"the original settings to resume it")
        merged = runs.merged_plan(old, new)
        merged["omegas"] = sorted(set(old["omegas"]) | set(new["omegas"]))
        kept = old.get("ref_point", list(DEFAULT_REF_POINT))
        if new["ref_point"] is None:  # a call without --ref-point keeps the folder's (a report's choice, not a default)
            merged["ref_point"] = kept
        elif list(new["ref_point"]) != list(kept):
            _say(f"note: {path}'s hypervolume reference point changes from {kept} to {new['ref_point']} (--ref-point)")
    else:
        refuse_foreign_folder(out, FRONT_FILE, (*METHODS, REPORT_DIR), "front")
        merged = {**new, "ref_point": new["ref_point"] if new["ref_point"] is not None else list(DEFAULT_REF_POINT)}
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, merged)
    return merged


def load_settings(out: str | Path) -> dict[str, Any]:
    """A front folder's front.json."""
    return runs.read_settings(out, FRONT_FILE, "front", ("methods", "seeds", "omegas", "steps", "episodes", "eval_seed"))


# ---------------------------------------------------------------------------------------------
# training and evaluation
# ---------------------------------------------------------------------------------------------
def _say(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] front: {msg}", flush=True)


def train_method(out: Path, settings: Mapping[str, Any], method: str, omegas: Sequence[float], seeds: Sequence[int],
                 progress: bool = False) -> dict[str, str]:
    """Train (or resume, or skip) every (omega, seed) run of ``method``; returns ``{run: how}``."""
    from hpamoec.experiments.train import resume, resume_population, train, train_population, trains_as_population
    from hpamoec.utils.runlog import latest_checkpoint_step

    steps = int(settings["steps"])
    # a fresh run starts clean (``overwrite``: the front owns its run folders, as a sweep does)
    run = runs.run_settings_of(settings, method, dict(settings.get("overrides") or {}))
    did: dict[str, str] = {}
    if trains_as_population(method):  # one population per seed, members over omega
        for seed in seeds:
            dirs = {w: run_dir_of(out, method, w, seed) for w in omegas}
            groups: dict[int | None, list[float]] = {}
            for w, d in dirs.items():
                if runs.is_trained(d, steps):
                    did[f"{method}/{omega_name(w)}/seed{seed}"] = "skipped"
                else:
                    groups.setdefault(latest_checkpoint_step(d), []).append(w)
            for at, ws in groups.items():
                names = ", ".join(omega_name(w) for w in ws)
                t0 = time.perf_counter()
                if at is None:
                    _say(f"{method}/seed{seed}: training {steps} transitions as one population over {len(ws)} omegas "
                         f"({names})")
                    pop, _ = train_population(run, [seed] * len(ws), [dirs[w] for w in ws],
                                              member_env_overrides=[{"reward": {"weights": weights_of(w)}} for w in ws],
                                              progress=progress, overwrite=True)
                    how = "trained"
                else:
                    _say(f"{method}/seed{seed}: resuming {names} from step {at} as one population")
                    pop, _ = resume_population([dirs[w] for w in ws], steps=steps, device=settings.get("device"),
                                                progress=progress)
                    how = "resumed"
                for w in ws:
                    runs.write_done(dirs[w], int(pop.num_timesteps), steps, how, t0, members=len(ws))
                    did[f"{method}/{omega_name(w)}/seed{seed}"] = how
                _say(f"{method}/seed{seed}: {len(ws)} members done in {time.perf_counter() - t0:.1f} s")
        return did
    for w in omegas:  # one run per (omega, seed)
        for seed in seeds:
            d, key = run_dir_of(out, method, w, seed), f"{method}/{omega_name(w)}/seed{seed}"
            if runs.is_trained(d, steps):
                did[key] = "skipped"
                continue
            t0 = time.perf_counter()
            if latest_checkpoint_step(d) is not None:
                _say(f"{key}: resuming from checkpoints/latest.pt")
                agent, _ = resume(d, steps=steps, device=settings.get("device"), progress=progress)
                did[key] = "resumed"
            else:
                _say(f"{key}: training {steps} transitions")
                env_over = merge_env_overrides(run.env_overrides, {"reward": {"weights": weights_of(w)}})
                agent, _ = train(dataclasses.replace(run, seed=int(seed), env_overrides=env_over), out=d,
                                 progress=progress, overwrite=True)
                did[key] = "trained"
            runs.write_done(d, int(agent.num_timesteps), steps, did[key], t0)
            _say(f"{key}: done in {time.perf_counter() - t0:.1f} s")
    return did


def evaluate_run(out: Path, settings: Mapping[str, Any], method: str, w: float, seed: int) -> bool:
    """Evaluate one run's final checkpoint on the front's test episodes unless ``eval/sim.json``
    already holds exactly those; returns whether it evaluated."""
    from hpamoec.agents.registry import load_agent, run_env_config
    from hpamoec.experiments.evaluate import checkpoint_field, evaluate
    from hpamoec.utils.io import read_json
    from hpamoec.utils.runlog import claim_run_dir

    d = run_dir_of(out, method, w, seed)
    csv = d / "eval" / "sim.csv"
    info = read_json(csv.with_suffix(".json"), None) if csv.exists() else None
    if isinstance(info, dict) and info.get("episodes") == int(settings["episodes"]) \
            and info.get("seed") == int(settings["eval_seed"]) and info.get("num_timesteps", 0) >= int(settings["steps"]):
        return False
    ckpt = d / "checkpoints" / "latest.pt"
    with claim_run_dir(d):
        agent = load_agent(ckpt, env=None, device="cpu")
        env_cfg, note = run_env_config(ckpt, agent)
        if note:
            _say(f"{method}/{omega_name(w)}/seed{seed}: note: {note}")
        res = evaluate(agent, method, env_cfg, episodes=int(settings["episodes"]), seed=int(settings["eval_seed"]),
                       num_envs=int(settings.get("eval_num_envs", 16)), out=csv, engine=settings.get("engine", "ours"),
                       extra={"checkpoint": checkpoint_field(ckpt, d),
                              "num_timesteps": int(agent.num_timesteps),
                              "run_seed": int(seed), "omega": weights_of(w)})
    s = res["summary"]
    _say(f"{method}/{omega_name(w)}/seed{seed}: R_safe {s['return_safe']:.2f}, R_gen {s['return_gen']:.2f}, "
         f"CR {s['CR_step']:.3f} %/step, AS {s['AS']:.2f} m/s ({res['seconds']:.1f} s)")
    return True


# ---------------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------------
POINT_COLUMNS = ("method", "label", "omega_safe", "omega_gen", "seed", "R_safe", "R_gen", "R_base", "CR_step",
                 "CR_episode", "AS", "VA", "AR", "episodes", "num_timesteps", "train_seconds", "population")


def collect_points(out: str | Path, settings: Mapping[str, Any]):
    """One row per evaluated (method, omega, seed): :data:`POINT_COLUMNS` (returns are means per
    episode; CR_step pooled per decision step, %); and the runs without an evaluation."""
    import pandas as pd

    from hpamoec.utils.io import read_json

    rows, missing = [], []
    for m, w, s in runs_of(settings):
        d = run_dir_of(out, m, w, s)
        info = read_json(d / "eval" / "sim.json", None)
        if not isinstance(info, dict) or info.get("episodes") != int(settings["episodes"]) \
                or info.get("seed") != int(settings["eval_seed"]):
            missing.append(f"{m}/{omega_name(w)}/seed{s}")
            continue
        sm, done = info["summary"], read_json(d / "done.json", {}) or {}
        rows.append({"method": m, "label": method_spec(m).label, "omega_safe": w, "omega_gen": weights_of(w)[1],
                     "seed": s, "R_safe": sm["return_safe"], "R_gen": sm["return_gen"], "R_base": sm["return_base"],
                     "CR_step": sm["CR_step"], "CR_episode": sm["CR_episode"], "AS": sm["AS"], "VA": sm["VA"],
                     "AR": sm["AR"], "episodes": int(sm["episodes"]), "num_timesteps": int(info.get("num_timesteps", 0)),
                     "train_seconds": float(done.get("seconds", math.nan)), "population": int(done.get("members", 1))})
    return pd.DataFrame(rows, columns=list(POINT_COLUMNS)), missing


def figure_front(points, path: Path) -> Path:
    """Two panels: (R_safe, R_gen) and (CR per step, AS); per method the seeds' points (small) and
    the seed-mean front over omega (line; the paper's omega starred)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for i, (m, g) in enumerate(points.groupby("method", sort=False)):
        c = colors[i % len(colors)]
        mean = g.groupby("omega_safe", as_index=False)[["R_safe", "R_gen", "CR_step", "AS"]].mean()
        for ax, (x, y) in zip(axes, (("R_safe", "R_gen"), ("CR_step", "AS"))):
            ax.scatter(g[x], g[y], s=12, color=c, alpha=0.35, linewidths=0)
            ax.plot(mean[x], mean[y], "-o", color=c, ms=4, lw=1.2, label=f"{method_spec(m).label} (seed mean)")
            paper = mean[np.isclose(mean["omega_safe"], PAPER_OMEGA_SAFE)]
            if len(paper):
                ax.scatter(paper[x], paper[y], marker="*", s=140, color=c, edgecolors="k", linewidths=0.6, zorder=5)
            for _, r in mean.iterrows():
                ax.annotate(f"{r['omega_safe']:.2f}", (r[x], r[y]), fontsize=6, color=c, xytext=(3, 3),
                            textcoords="offset points")
    axes[0].set(xlabel="mean episode return R_safe", ylabel="mean episode return R_gen",
                title="front over omega_safe (labels); * = paper's (0.4, 0.6)")
    axes[1].set(xlabel="CR per decision step [%] (lower is safer)", ylabel="AS [m/s]", title="the paper's metrics")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=130)
    return path


def _budget(points) -> list[dict[str, Any]]:
    """Training wall time per method (a population's members share one wall time: counted once)."""
    out = []
    for m, g in points.groupby("method", sort=False):
        if (g["population"] > 1).any():
            wall = g.groupby("seed")["train_seconds"].max().sum()
        else:
            wall = g["train_seconds"].sum()
        transitions = int(g["num_timesteps"].sum())
        out.append({"method": m, "runs": len(g), "transitions": transitions, "wall_s": float(wall),
                    "transitions_per_s": transitions / wall if wall > 0 else math.nan})
    return out


def make_report(out: str | Path, ref_point: Sequence[float] | None = None, figures: bool = True,
                report_dir: str | Path | None = None) -> dict[str, Any]:
    """Write ``report_dir`` (default OUT/report/) from the evaluated runs: points.csv,
    nondominated.csv, indicators.csv, comparisons.csv, front.png, front.md, report.json; returns
    their paths and the tables."""
    from hpamoec.utils.io import atomic_write_json, atomic_write_text

    out = Path(out)
    settings = load_settings(out)
    ref = tuple(float(v) for v in (ref_point if ref_point is not None else settings.get("ref_point")
                                   or DEFAULT_REF_POINT))
    points, missing = collect_points(out, settings)
    if points.empty:
        raise ValueError(f"{out}: no run has an evaluation on the front's test episodes yet (eval/sim.json); "
                         f"train first: hpamoec front --out {out} --steps N ...")
    rep = Path(report_dir) if report_dir is not None else out / REPORT_DIR
    if rep.exists() and not rep.is_dir():
        raise ValueError(f"--report-out {rep} is a file, not a folder")
    rep.mkdir(parents=True, exist_ok=True)
    per_seed = seed_indicators(points, ref)
    ind, nd = indicators(points, ref, per_seed)
    comp = compare_methods(points, ref, per_seed)
    files = {"points": rep / "points.csv", "nondominated": rep / "nondominated.csv",
             "indicators": rep / "indicators.csv", "comparisons": rep / "comparisons.csv",
             "markdown": rep / "front.md", "json": rep / "report.json"}
    atomic_write_text(files["comparisons"], comp.to_csv(index=False))
    atomic_write_text(files["points"], points.to_csv(index=False))
    atomic_write_text(files["nondominated"], nd.to_csv(index=False))
    atomic_write_text(files["indicators"], ind.to_csv(index=False))
    if figures:
        files["figure"] = figure_front(points, rep / "front.png")
    budget = _budget(points)
    below = int((~np.all(points[["R_safe", "R_gen"]].to_numpy(float) > np.asarray(ref), axis=1)).sum())
    lines = [f"# Pareto front over omega: {out}", "",
             f"{int(settings['steps'])} transitions per run ({settings['preset']} preset, B = {settings['num_envs']}), "
             f"seeds {settings['seeds']}, omega_safe {settings['omegas']}; {int(settings['episodes'])} test episodes "
             f"(seeds {settings['eval_seed']}..{int(settings['eval_seed']) + int(settings['episodes']) - 1}).", "",
             f"Hypervolume: pymoo's HV indicator of each seed's (R_safe, R_gen) points (mean episode returns) above the "
             f"reference point {ref}; expected utility: mean over omega_safe ~ U[0, 1] ({EU_WEIGHTS}-point grid) of "
             f"max over the points of w R_safe + (1 - w) R_gen. Mean over seeds and {int(CI_LEVEL * 100)} % "
             f"percentile-bootstrap CI ({RESAMPLES} resamples of the seeds; experiments/stats.py).", "",
             "| method | indicator | mean | CI | seeds | of the seed-mean front |", "|---|---|---|---|---|---|"]
    for _, r in ind.iterrows():
        lines.append(f"| {method_spec(r['method']).label} | {r['indicator']} | {r['mean']:.4g} | "
                     f"[{r['ci_lo']:.4g}, {r['ci_hi']:.4g}] | {r['seeds']} | {r['of_seed_mean_front']:.4g} |")
    if len(comp):
        lines += ["", "Paired by seed (method − other; Student-t 95 % CI and paired t-test, experiments/stats.py):", "",
                  "| indicator | method − other | mean difference | 95 % CI | p | seeds |", "|---|---|---|---|---|---|"]
        for _, r in comp.iterrows():
            ci = f"[{r['ci_lo']:.4g}, {r['ci_hi']:.4g}]" if math.isfinite(r["ci_lo"]) else "–"
            p = f"{r['p_paired_t']:.2g}" if math.isfinite(r["p_paired_t"]) else "–"
            lines.append(f"| {r['indicator']} | {method_spec(r['method']).label} − {method_spec(r['other']).label} | "
                         f"{r['delta']:.4g} | {ci} | {p} | {r['seeds']} |")
    lines += ["", "| method | omega_safe | R_safe | R_gen | CR step [%] | CR episode [%] | AS [m/s] | VA | seeds |",
              "|---|---|---|---|---|---|---|---|---|"]
    for (m, w), g in points.groupby(["method", "omega_safe"], sort=False):
        lines.append(f"| {method_spec(m).label} | {w:.4f} | {g['R_safe'].mean():.3f} | {g['R_gen'].mean():.3f} | "
                     f"{g['CR_step'].mean():.3f} | {g['CR_episode'].mean():.2f} | {g['AS'].mean():.2f} | "
                     f"{g['VA'].mean():.3f} | {len(g)} |")
    lines += ["", "Training wall time (population members share one): "
              + "; ".join(f"{b['method']} {b['transitions']} transitions in {b['wall_s']:.0f} s "
                          f"({b['transitions_per_s']:.0f}/s)" for b in budget)]
    if below:
        lines += ["", f"Note: {below} point(s) do not dominate the reference point and add no hypervolume."]
    if missing:
        lines += ["", f"Not evaluated yet ({len(missing)}): " + ", ".join(missing[:10]) + (" ..." if len(missing) > 10 else "")]
    atomic_write_text(files["markdown"], "\n".join(lines) + "\n")
    atomic_write_json(files["json"], {"ref_point": list(ref), "eu_weights": EU_WEIGHTS, "eu_distribution":
                                      "omega_safe ~ U[0, 1], omega_gen = 1 - omega_safe",
                                      "bootstrap": {"resamples": RESAMPLES, "level": CI_LEVEL,
                                                    "seed": BOOTSTRAP_SEED},
                                      "budget": budget, "missing": missing, "points_below_ref": below,
                                      "files": {k: str(v.name) for k, v in files.items()}})
    return {"files": files, "points": points, "indicators": ind, "nondominated": nd, "comparisons": comp,
            "missing": missing}


# ---------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------
def front(cfg: FrontConfig) -> dict[str, Any]:
    """Prepare the front folder, train and evaluate its unfinished runs, write the report."""
    _check(cfg)
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a front folder")
    from hpamoec.utils.device import check_device

    check_device(cfg.device)
    new = {"methods": list(cfg.methods), "seeds": [int(s) for s in cfg.seeds], "omegas": [float(w) for w in cfg.omegas],
           "steps": int(cfg.steps), "preset": cfg.preset, "recipe": cfg.recipe, "eval_every": int(cfg.eval_every),
           "val_episodes": int(cfg.val_episodes), "num_envs": int(cfg.num_envs), "episodes": int(cfg.episodes),
           "eval_seed": int(cfg.eval_seed), "eval_num_envs": int(cfg.eval_num_envs),
           "overrides": {k: str(v) for k, v in dict(cfg.overrides or {}).items()},
           "env_overrides": dict(cfg.env_overrides or {}), "checkpoint_every": cfg.checkpoint_every,
           "device": cfg.device, "engine": cfg.engine,
           "ref_point": list(cfg.ref_point) if cfg.ref_point is not None else None,  # None: the folder's, or the default
           "created": time.strftime("%Y-%m-%dT%H:%M:%S")}
    settings = _merge_settings(out, new)
    t0 = time.perf_counter()
    trained = {}
    for m in cfg.methods:  # this call's methods, seeds and omegas (the folder may hold more)
        trained.update(train_method(out, settings, m, cfg.omegas, cfg.seeds, cfg.progress))
    evaluated = sum(evaluate_run(out, settings, m, w, s) for m in cfg.methods for w in cfg.omegas for s in cfg.seeds)
    _say(f"{sum(v != 'skipped' for v in trained.values())} runs trained, {evaluated} evaluated "
         f"({time.perf_counter() - t0:.1f} s)")
    return {"trained": trained, "evaluated": evaluated, "report": make_report(out, cfg.ref_point,
                                                                              report_dir=cfg.report_dir)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "examples:\n"
        "  hpamoec front --steps 50000 --seeds 0-2 --out runs/front50k          # docs/results.md's front\n"
        "  hpamoec front --steps 300 --seeds 0 --omegas 0.2,0.8 --episodes 4 --env-set duration=10 --out /tmp/f\n"
        "  hpamoec front --report --out runs/front50k                           # the report only\n"
        "  hpamoec front --report --out results/front50k --report-out /tmp/rep  # ... into another folder\n"
        "Re-running the same command resumes (finished runs skipped, interrupted ones continue from\n"
        "checkpoints/latest.pt). See docs/results.md, 'Beyond the paper: the Pareto front over omega'."
    )
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                   help="comma-separated learning methods (default: %(default)s); HPA-MoEC-family methods train "
                        "one population per seed over the omegas")
    p.add_argument("--seeds", default="0-2", help="seeds, e.g. 0-2 or 0,2,7 (default: %(default)s)")
    p.add_argument("--omegas", default=None,
                   help="omega_safe values, omega = (w, 1 - w) on (R_safe, R_gen) (default: 7 values from 0.1 to 0.9 "
                        "plus the paper's 0.4: " + ",".join(f"{w:g}" for w in DEFAULT_OMEGAS) + ")")
    add_shared(p, ["--steps", "--out", "--preset", "--recipe", "--num-envs", "--episodes", "--eval-every",
                   "--val-episodes"], {
        "--steps": {"help": "training transitions per run / population member (docs/results.md's "
                            "front: 50000), " + STEPS_ROUNDING + "; required unless --report"},
        "--out": {"required": True, "help": "front folder OUT"},
        "--episodes": {"help": "test episodes per run, the same seeded ones for all (default: %(default)s)"}})
    p.add_argument("--eval-seed", type=int, default=DEFAULT_EVAL_SEED,
                   help="test episode k starts from seed EVAL_SEED + k (default: %(default)s)")
    p.add_argument("--eval-num-envs", type=int, default=16,
                   help="roads stepped in parallel in evaluation (does not change results; default: %(default)s)")
    p.add_argument("--ref-point", default=None, metavar="R_SAFE,R_GEN",
                   help="hypervolume reference point in return units (default: 0,0, the worst attainable returns "
                        "with normalised rewards; required with --env-set reward.normalize=false; negative values as --ref-point=-5,-5)")
    p.add_argument("--report", action="store_true",
                   help="only write the report (OUT/report/, or --report-out) from the runs evaluated so far "
                        "(no training)")
    p.add_argument("--report-out", default=None, metavar="DIR",
                   help="report folder, as `hpamoec report --out` (default: OUT/report); e.g. regenerate a "
                        "committed front's report elsewhere to compare it")
    add_shared(p, ["--set", "--env-set", "--checkpoint-every", "--device", "--engine", "--torch-threads",
                   "--progress", "--debug"], {
        "--set": {"help": "agent config override for every method (repeatable; omega is set by --omegas)"},
        "--env-set": {"help": "env config override (repeatable; reward.weights is set by --omegas)"}})


# what `front --report` reads; any other flag trains or tests, so --report would ignore it
REPORT_FLAGS = ("out", "report", "report_out", "ref_point", "debug", "torch_threads", "progress", "device")


def _flags_report_ignores(args: argparse.Namespace) -> list[str]:
    """The flags given with --report that only training or testing reads (not their defaults)."""
    q = argparse.ArgumentParser()
    add_arguments(q)
    base = vars(q.parse_args(["--out", str(args.out), "--report"]))
    return ["--" + k.rstrip("_").replace("_", "-") for k, v in vars(args).items()
            if k in base and k not in REPORT_FLAGS and v != base[k]]


def run(args: argparse.Namespace) -> int:
    if args.report:
        ignored = _flags_report_ignores(args)
        if ignored:
            raise ValueError(f"--report writes the report of every run in {args.out}'s front.json and trains nothing, "
                             f"so {', '.join(ignored)} would be ignored; drop them (or drop --report to train)")
        res = make_report(args.out, parse_ref_point(args.ref_point), report_dir=args.report_out)
    else:
        if not args.steps:
            raise ValueError("--steps is required (training transitions per run), unless --report")
        res = front(FrontConfig.from_args(args))["report"]
    files = res["files"]
    print(f"front {args.out}: wrote {', '.join(str(files[k]) for k in files)}")
    for _, r in res["indicators"].iterrows():
        print(f"  {method_spec(r['method']).label:<10s} {r['indicator']:<17s} {r['mean']:.4g} "
              f"[{r['ci_lo']:.4g}, {r['ci_hi']:.4g}] over {r['seeds']} seed(s)")
    if res["missing"]:
        print(f"  {len(res['missing'])} runs not evaluated yet", file=sys.stderr)
    return 0

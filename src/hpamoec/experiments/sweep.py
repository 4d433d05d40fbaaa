"""``hpamoec sweep``: train and evaluate methods x seeds, on local worker processes or on Ray.

The sweep folder's layout and the state of its runs are experiments/runs.py's (docs/experiments.md);
this module checks the flags and writes the folder's settings (sweep.json); experiments/pool.py
runs the workers, experiments/worker.py is one (this module's ``--worker`` entry point).

Each (method, seed) is one *run*: train (or resume from ``checkpoints/latest.pt``, or skip when
``done.json`` exists), then evaluate the final checkpoint on every scenario whose CSV is missing
(or, for ``highd``, was replayed at another ``--highd-speed-scale``), and (``--eval-at``) the step
checkpoint of every training-budget milestone on ``sim`` (experiments/worker.py).
Runs execute in worker processes (``python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD
SEEDS``): by default the seeds of each HPA-MoEC-family method are one process that trains them as
one population (agents/population.py), every other run its own process;
``--one-process-per-run`` gives every run its own. A crash only loses its own process's runs, and
re-running the same command continues where it stopped. Stopping a local sweep (SIGTERM to its
process, or Ctrl-C) ends its workers too, so none is left holding its run folders.

Every run is evaluated on the same test episodes (episode k starts from seed ``eval_seed + k``),
so differences between seeds come from training only. The rule-based driver (``rule``) has no
training and is deterministic: it has one run, ``rule/seed0``, with eval files only.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.agents.resources import MAX_ROADS, MAX_STEPS
from hpamoec.experiments.cli_args import ARGUMENTS, STEPS_ROUNDING, add_shared
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED  # one default for every evaluation
from hpamoec.experiments.flags import (check_eval_at, parse_eval_at, parse_method_overrides, parse_methods,
                                       parse_seeds, validate_overrides)
from hpamoec.experiments.pool import SweepStopped, Tracker, execute
from hpamoec.experiments.run_settings import every_run
from hpamoec.experiments.runs import (EVAL_AT_EPISODES, HIGHD_SPEED_SCALE, IDENTITY_KEYS, OLD_DEFAULTS, RULE_SEEDS,
                                      SCENARIOS, SWEEP_FILE, highd_replay, is_finished, load_settings, merged_plan,
                                      run_dir_of, runs_of)
from hpamoec.utils.config import doc, field_docs, parse_env_overrides, require_at_least
from hpamoec.utils.runlog import describe_diff, refuse_foreign_folder, settings_diff


# ---------------------------------------------------------------------------------------------
# the sweep's settings (sweep.json)
# ---------------------------------------------------------------------------------------------
def _merge_settings(runs_dir: Path, new: dict[str, Any], retry_failed: bool = False) -> dict[str, Any]:
    """Write sweep.json; an existing one must agree on the identity keys (methods, seeds, scenarios
    are merged, so a sweep can be extended).

    ``retry_failed``: other settings are accepted when every run they change is unfinished (failed
    or interrupted); those runs' outputs are cleared so they start over with the new settings.
    Finished runs keep their settings check.

    ``eval_at`` and ``eval_at_episodes`` are evaluation-only settings, not identity keys (like
    ``eval_num_envs``): a milestone evaluates a step checkpoint the run already keeps, so adding,
    changing or removing milestones never retrains a run. A value given (not None) replaces the
    folder's, an omitted one (None) keeps it, so re-running to add seeds or methods keeps the
    milestones; the runs then lack only the new milestones' files (and, after another
    ``eval_at_episodes``, milestone files of the other episode count are evaluated again).
    ``highd_speed_scale`` is evaluation-only in the same way: training never sees it, so a change
    only evaluates ``eval/highd.*`` again (:func:`final_current`).
    """
    from hpamoec.utils.io import atomic_write_json

    path = runs_dir / SWEEP_FILE
    reset: tuple[dict[str, Any], set[str], str] | None = None
    if path.exists():
        old = {**OLD_DEFAULTS, **load_settings(runs_dir)}
        diff = settings_diff(old, new, IDENTITY_KEYS)
        old_over = old.get("overrides", {})
        changed = set(old.get("methods", [])) | set(new["methods"]) if diff else set()
        per_method = settings_diff(old_over, new["overrides"], [m for m in new["overrides"] if m in old_over])
        changed |= {m for m, _, _ in per_method}
        diff += [(f"--set for {m}", a, b) for m, a, b in per_method]
        if diff:
            detail = describe_diff(diff)
            if not retry_failed:
                raise ValueError(f"{runs_dir} holds a sweep with other settings ({detail}); use another --out, "
                                 f"repeat the original settings to resume it, or add --retry-failed to redo its "
                                 f"unfinished runs with the new settings")
            reset = (old, changed, detail)
        merged = merged_plan(old, new)
        merged["scenarios"] = [s for s in SCENARIOS if s in set(old.get("scenarios", [])) | set(new["scenarios"])]
        merged["overrides"] = {**old_over, **new["overrides"]}
        if old.get("highd_dir") and not new.get("highd_dir"):
            merged["highd_dir"] = old["highd_dir"]
        elif old.get("highd_dir") and Path(old["highd_dir"]).resolve() != Path(new["highd_dir"]).resolve():
            # the finished runs' HighD evaluations replayed the folder's recordings: another folder
            # would test the new runs on other data, with nothing to tell the two apart
            raise ValueError(f"--highd-dir {new['highd_dir']}: {runs_dir}'s HighD evaluations replay "
                             f"{old['highd_dir']} (sweep.json highd_dir); repeat it, or use another --out")
    else:
        merged, old = dict(new), {}
    for key, default in (("eval_at", []), ("eval_at_episodes", EVAL_AT_EPISODES),
                         ("highd_speed_scale", HIGHD_SPEED_SCALE)):
        if merged.get(key) is None:
            merged[key] = old.get(key) if old.get(key) is not None else default
    merged["eval_at"] = [int(m) for m in merged["eval_at"]]
    if new.get("eval_at_episodes") is not None and not merged["eval_at"]:  # given now, for no milestone
        raise ValueError(f"--eval-at-episodes {new['eval_at_episodes']} sets the test episodes of the --eval-at "
                         f"milestones, but the sweep has none: add --eval-at STEPS or drop --eval-at-episodes")
    highd_replay(merged, f"{path} highd_speed_scale")  # a hand-edited folder value fails here, in one line
    merged["highd_speed_scale"] = float(merged["highd_speed_scale"])
    _check_eval_at(merged)  # before --retry-failed clears anything
    if reset is not None:
        _reset_unfinished(runs_dir, *reset)
    runs_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, merged)
    return merged


def _check_eval_at(settings: Mapping[str, Any]) -> None:
    """A sweep with --eval-at milestones: --eval-at-episodes fits in --episodes, and every learning
    method keeps step checkpoints along training (checkpoint_every > 0, save_step_checkpoints)
    with one at each milestone (a multiple of checkpoint_every)."""
    if not settings["eval_at"]:
        return
    n, episodes = int(settings["eval_at_episodes"]), int(settings["episodes"])
    if n > episodes:
        raise ValueError(f"--eval-at-episodes {n} must be <= --episodes {episodes} (its episodes are the first ones "
                         f"of the final evaluation; the default is {EVAL_AT_EPISODES})")
    for m in settings["methods"]:
        spec = method_spec(m)
        if not spec.learns:
            continue
        over = dict(settings["overrides"].get(m, {}))
        if settings.get("checkpoint_every") is not None:
            over["checkpoint_every"] = settings["checkpoint_every"]
        cfg, _ = spec.resolve(settings["preset"], over, settings.get("env_overrides"), settings.get("recipe", "paper"))
        if int(cfg.checkpoint_every) <= 0 or not cfg.save_step_checkpoints:
            raise ValueError(f"--eval-at needs step checkpoints along training, but {m} keeps none "
                             f"(checkpoint_every = {cfg.checkpoint_every}, save_step_checkpoints = "
                             f"{cfg.save_step_checkpoints}): give --checkpoint-every N > 0 (at most "
                             f"the milestones' spacing) and keep save_step_checkpoints=true, or drop --eval-at")
        every = int(cfg.checkpoint_every)
        off = [ms for ms in settings["eval_at"] if ms < int(settings["steps"]) and ms % every]
        if off:  # tested on the next checkpoint, up to checkpoint_every later, under M's label
            ms = off[0]
            raise ValueError(f"--eval-at {ms} is not a multiple of {m}'s checkpoint_every {every}: it would be tested "
                             f"on the checkpoint near {(ms // every + 1) * every} and labelled {ms}; give milestones "
                             f"on the checkpoint grid, or a --checkpoint-every that divides them")


def _reset_unfinished(runs_dir: Path, old: Mapping[str, Any], methods: set[str], detail: str) -> None:
    """--retry-failed: refuse when a run the new settings change has finished; else clear the
    outputs of those runs (each claimed, so a run still in progress elsewhere is refused)."""
    from hpamoec.utils.runlog import claim_run_dir, clear_run_outputs

    runs = [(m, s) for m, s in runs_of(old) if m in methods]
    finished = [f"{m}/seed{s}" for m, s in runs if is_finished(run_dir_of(runs_dir, m, s), m, old)]
    if finished:
        shown = ", ".join(finished[:6]) + (", ..." if len(finished) > 6 else "")
        raise ValueError(f"--retry-failed: {runs_dir} has runs finished under its settings that the new ones would "
                         f"change ({shown}; {detail}); finished runs keep their settings: use another --out")
    for m, s in runs:
        run_dir = run_dir_of(runs_dir, m, s)
        if run_dir.is_dir():
            with claim_run_dir(run_dir):
                gone = clear_run_outputs(run_dir)
            if gone:
                print(f"sweep {runs_dir}: --retry-failed: {m}/seed{s} starts over with the new settings "
                      f"(cleared {', '.join(gone)})", flush=True)


def _check_highd(settings: Mapping[str, Any]) -> None:
    if "highd" not in settings["scenarios"]:
        return
    if not settings.get("highd_dir"):
        raise ValueError("--scenarios highd needs --highd-dir PATH (a folder of HighD-format recordings)")
    if not Path(settings["highd_dir"]).is_dir():
        raise FileNotFoundError(f"--highd-dir {settings['highd_dir']}: no such folder")
    from hpamoec.data.highd_read import list_recordings

    if not list_recordings(settings["highd_dir"]):
        raise ValueError(f"--highd-dir {settings['highd_dir']}: no HighD recordings in it (expected "
                         f"XX_tracks.csv, XX_tracksMeta.csv and XX_recordingMeta.csv files)")


# ---------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepConfig:
    """Everything one ``hpamoec sweep`` call is given (the CLI builds it with :meth:`from_args`)."""

    out: str = doc("Sweep folder RUNS_DIR.", "")
    methods: tuple[str, ...] = doc("Methods to run, in METHODS order.", tuple(METHODS))
    seeds: tuple[int, ...] = doc("Training seeds of every learning method (paper: six).", (0, 1, 2, 3, 4, 5))
    steps: int = doc("Training transitions per run (paper: 200,000).", 0)
    preset: str = doc(every_run("preset"), "cpu")
    num_envs: int = doc(every_run("num_envs"), 16)
    episodes: int = doc("Test episodes per run and scenario (paper: 200).", 200)
    scenarios: tuple[str, ...] = doc("Test scenarios: sim and/or highd.", ("sim",))
    highd_dir: str | None = doc("Folder of HighD-format recordings (for the highd scenario).", None)
    highd_speed_scale: float | None = doc(
        "Slow-motion factor s in (0, 1] of the highd scenario's replay (ReplayConfig.speed_scale: speeds x s, "
        "accelerations x s^2; the paper's protocol for real HighD traffic: 1/3 = 0.3333, docs/highd.md); "
        "evaluation-only: a change evaluates eval/highd.* again, never retrains; None: the sweep folder's "
        "(sweep.json), 1 (real speed) for a new sweep. Needs highd in scenarios.", None)
    overrides: Mapping[str, Mapping[str, str]] = doc("Agent config overrides per learning method.", None)
    env_overrides: Mapping[str, Any] = doc("Env config overrides (nested dict, as --env-set builds it).", None)
    backend: str = doc("Where runs execute: 'local' processes or 'ray' tasks.", "local")
    workers: int | None = doc("Parallel runs (None: the number of CPU cores).", None)
    ray_address: str | None = doc("An existing Ray cluster ('auto' or HOST:PORT); None starts a local one.", None)
    eval_seed: int = doc("Test episode k starts from seed eval_seed + k, the same for every run.", DEFAULT_EVAL_SEED)
    eval_num_envs: int = doc("Roads stepped in parallel in evaluation (does not change results).", 16)
    checkpoint_every: int | None = doc(every_run("checkpoint_every"), None)
    eval_at: tuple[int, ...] | None = doc(
        "Training budgets (transitions) at which each learning run's step checkpoint is evaluated on sim, besides "
        "the final evaluation; () none; None: the sweep folder's (sweep.json), none for a new sweep.", None)
    eval_at_episodes: int | None = doc(
        "Test episodes per eval_at evaluation: the first of the final evaluation's (seeds eval_seed + k); "
        "None: the sweep folder's, else 100.", None)
    device: str = doc(every_run("device"), "auto")
    recipe: str = doc("Training recipe of every learning method: 'paper' or 'authors' (docs/paper-notes.md, "
                      "'Training recipes').", "paper")
    eval_every: int = doc("Transitions between validations of every learning run (0: none; docs/experiments.md).",
                          10_000)
    val_episodes: int = doc(every_run("val_episodes"), 20)
    torch_threads: int | None = doc(
        "Torch/OpenMP threads per worker process (None: 1, as `hpamoec train`; 0: torch's default). One "
        "thread per worker, because two sweeps at 2 threads each on 2 cores trained 7x slower "
        "(docs/performance.md); give more only when the cores are the sweep's alone.", None)
    engine: str = doc(every_run("engine") + " (training and the sim scenario)", "ours")
    one_process_per_run: bool = doc(
        "Train every (method, seed) in its own process; False: the seeds of each HPA-MoEC-family method train "
        "as one population in one process (agents/population.py).", False)
    retry_failed: bool = doc("Accept other settings when every run they change is unfinished; those runs start over.",
                             False)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "SweepConfig":
        methods = parse_methods(args.methods)
        return cls(out=args.out, methods=tuple(methods), seeds=tuple(parse_seeds(args.seeds)), steps=args.steps,
                   preset=args.preset, num_envs=args.num_envs, episodes=args.episodes,
                   scenarios=tuple(s.strip() for s in args.scenarios.split(",") if s.strip()),
                   highd_dir=args.highd_dir, highd_speed_scale=getattr(args, "highd_speed_scale", None),
                   overrides=parse_method_overrides(args.set_, methods),
                   env_overrides=parse_env_overrides(args.env_set), backend=args.backend, workers=args.workers,
                   ray_address=args.ray_address, eval_seed=args.eval_seed, eval_num_envs=args.eval_num_envs,
                   checkpoint_every=args.checkpoint_every, eval_at=parse_eval_at(getattr(args, "eval_at", None)),
                   eval_at_episodes=getattr(args, "eval_at_episodes", None), device=args.device,
                   recipe=args.recipe, eval_every=args.eval_every, val_episodes=args.val_episodes,
                   torch_threads=args.torch_threads,
                   engine=args.engine, retry_failed=args.retry_failed,
                   one_process_per_run=bool(getattr(args, "one_process_per_run", False)))


def sweep(cfg: SweepConfig) -> Tracker:
    """Prepare the sweep folder and execute its unfinished runs (see the module doc)."""
    runs_dir, methods, preset = Path(cfg.out), list(cfg.methods), cfg.preset
    if not cfg.out:
        raise ValueError("--out: no sweep folder given")
    for flag, value, most in (("--steps", cfg.steps, MAX_STEPS), ("--episodes", cfg.episodes, None),
                              ("--num-envs", cfg.num_envs, MAX_ROADS), ("--eval-num-envs", cfg.eval_num_envs, MAX_ROADS)):
        require_at_least(flag, value, maximum=most)
    if cfg.workers is not None and cfg.workers < 1:
        raise ValueError(f"--workers must be >= 1 (omit it for one per CPU core), got {cfg.workers}")
    if cfg.checkpoint_every is not None and cfg.checkpoint_every < 0:
        raise ValueError(f"--checkpoint-every must be >= 0 (0 = only at the end of training), got {cfg.checkpoint_every}")
    from hpamoec.experiments.train import check_validation_flags

    check_validation_flags(cfg.eval_every, cfg.val_episodes)
    if cfg.eval_seed < 0:
        raise ValueError(f"--eval-seed must be >= 0, got {cfg.eval_seed}")
    from hpamoec.experiments.evaluate import check_test_apart_from_validation

    check_test_apart_from_validation(cfg.eval_seed, cfg.episodes, cfg.eval_every, cfg.val_episodes)
    if cfg.eval_at is not None:
        check_eval_at(cfg.eval_at, cfg.steps)
    if cfg.eval_at_episodes is not None and not 1 <= cfg.eval_at_episodes <= cfg.episodes:
        raise ValueError(f"--eval-at-episodes must be >= 1 and <= --episodes {cfg.episodes}, got {cfg.eval_at_episodes}")
    if cfg.highd_speed_scale is not None:
        highd_replay({"highd_speed_scale": cfg.highd_speed_scale}, "--highd-speed-scale")
        if "highd" not in cfg.scenarios:
            raise ValueError(f"--highd-speed-scale {cfg.highd_speed_scale} only applies to the highd scenario, "
                             f"but --scenarios is {','.join(cfg.scenarios) or 'empty'}: add highd to --scenarios "
                             f"or drop --highd-speed-scale")
    if cfg.ray_address and cfg.backend != "ray":
        raise ValueError(f"--ray-address {cfg.ray_address} names a Ray cluster, but --backend is {cfg.backend}: "
                         f"add --backend ray or drop --ray-address")
    if cfg.highd_dir is not None and "highd" not in cfg.scenarios:
        raise ValueError(f"--highd-dir {cfg.highd_dir} only applies to the highd scenario, but --scenarios is "
                         f"{','.join(cfg.scenarios) or 'empty'}: add highd to --scenarios or drop --highd-dir")
    from hpamoec.utils.device import check_device, check_threads

    check_threads(cfg.torch_threads)
    check_device(cfg.device)
    if runs_dir.exists() and not runs_dir.is_dir():
        raise ValueError(f"--out {runs_dir} is a file, not a sweep folder")
    refuse_foreign_folder(runs_dir, SWEEP_FILE, METHODS, "sweep")
    scenarios = list(cfg.scenarios)
    for sc in scenarios:
        if sc not in SCENARIOS:
            raise ValueError(f"unknown scenario {sc!r}; expected some of {list(SCENARIOS)}")
    if not methods:
        raise ValueError("--methods: no method given")
    for m in methods:
        spec = method_spec(m)
        if spec.learns and preset not in spec.presets:
            raise ValueError(f"--preset {preset!r} is not a preset of {m!r} (has {list(spec.presets)})")
    over = {m: dict(v) for m, v in (cfg.overrides or {}).items()}
    for m in methods:
        if method_spec(m).learns:
            over.setdefault(m, {})
    env_overrides = dict(cfg.env_overrides or {})
    notes = validate_overrides(over, preset, env_overrides, cfg.recipe)
    workers = max(1, int(cfg.workers or os.cpu_count() or 1))
    threads = 1 if cfg.torch_threads is None else int(cfg.torch_threads)  # 0: torch's default (no env setting)
    new = {"methods": methods, "seeds": [int(s) for s in cfg.seeds], "steps": int(cfg.steps), "preset": preset,
           "recipe": cfg.recipe, "eval_every": int(cfg.eval_every), "val_episodes": int(cfg.val_episodes),
           "num_envs": int(cfg.num_envs), "episodes": int(cfg.episodes), "eval_seed": int(cfg.eval_seed),
           "eval_num_envs": int(cfg.eval_num_envs), "scenarios": scenarios,
           "highd_dir": str(cfg.highd_dir) if cfg.highd_dir else None,
           "highd_speed_scale": None if cfg.highd_speed_scale is None else float(cfg.highd_speed_scale),
           "env_overrides": env_overrides,
           "overrides": over, "checkpoint_every": cfg.checkpoint_every, "device": cfg.device, "torch_threads": threads,
           "eval_at": None if cfg.eval_at is None else [int(m) for m in cfg.eval_at],
           "eval_at_episodes": None if cfg.eval_at_episodes is None else int(cfg.eval_at_episodes),
           "engine": cfg.engine,
           "rule_seeds": list(RULE_SEEDS), "created": time.strftime("%Y-%m-%dT%H:%M:%S")}
    _check_highd(new)
    settings = _merge_settings(runs_dir, new, retry_failed=cfg.retry_failed)
    # this invocation runs its own methods/seeds (the folder may hold more from earlier calls)
    wanted = runs_of({**settings, "methods": methods, "seeds": list(cfg.seeds)})
    todo = [(m, s) for m, s in wanted if not is_finished(run_dir_of(runs_dir, m, s), m, settings)]
    skipped = len(wanted) - len(todo)
    for note in notes:  # after every refusal, so that a refusal stays one line
        print(f"hpamoec sweep: {note}", file=sys.stderr, flush=True)
    if skipped:
        print(f"sweep {runs_dir}: {skipped} of {len(wanted)} runs already finished, skipping them", flush=True)
    return execute(runs_dir, todo, backend=cfg.backend, workers=workers, ray_address=cfg.ray_address, threads=threads,
                   populations=not cfg.one_process_per_run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "examples:\n"
        "  hpamoec sweep --methods hpa-moec,sac-h,rule --seeds 0-5 --steps 200000 --preset paper --out runs/paper\n"
        "  hpamoec sweep --methods dqn,ppo-h --seeds 0-1 --steps 2000 --env-set duration=20 --out runs/quick\n"
        "  hpamoec sweep ... --backend ray --ray-address auto      # on a Ray cluster (shared RUNS_DIR)\n"
        "  hpamoec sweep --methods hpa-moec,sac-h --seeds 0-2 --steps 200000 --checkpoint-every 10000 \\\n"
        "      --eval-at 20000,50000,100000,200000 --eval-at-episodes 100 --out runs/budget\n"
        "      # also test each run's step checkpoint at 20k, 50k, 100k transitions: eval/steps/sim_<M>.csv\n"
        "Re-running the same command resumes: finished runs are skipped, interrupted ones resume from\n"
        "their last checkpoint, missing evaluations are run. See docs/experiments.md."
    )
    p.add_argument("--methods", default="all",
                   help="comma-separated methods (default: all): " + ", ".join(METHODS))
    p.add_argument("--seeds", default="0-5", help="seeds, e.g. 0-5 or 0,2,7 (paper: six; default: %(default)s)")
    add_shared(p, ["--steps", "--out", "--preset", "--recipe", "--eval-every", "--val-episodes", "--num-envs",
                   "--episodes"], {
        "--steps": {"required": True, "help": f"training transitions per run (paper: 200000), {STEPS_ROUNDING}"},
        "--out": {"required": True, "help": "sweep folder RUNS_DIR"},
        "--num-envs": {"help": "roads per training run, B (default: %(default)s)"},
        "--episodes": {"help": "test episodes per run and scenario (default: %(default)s)"}})
    p.add_argument("--eval-seed", type=int, default=DEFAULT_EVAL_SEED,
                   help="test episode k starts from seed EVAL_SEED + k, the same for every run (default: %(default)s)")
    p.add_argument("--eval-num-envs", type=int, default=16, help="roads stepped in parallel in evaluation "
                   "(does not change results; default: %(default)s)")
    p.add_argument("--scenarios", default="sim", help="test scenarios: sim[,highd] (default: %(default)s)")
    p.add_argument("--eval-at", default=None, metavar="M1,M2,...",
                   help="training budgets (transitions, sorted, <= --steps) at which each learning run's step "
                        "checkpoint (the first at or after M) is also evaluated on sim, into "
                        "RUN/eval/steps/sim_<M>.csv / .json; a budget equal to the run's final step count uses the "
                        "first --eval-at-episodes episodes of eval/sim.csv; 'none' drops them (default: the sweep "
                        "folder's, none for a new sweep)")
    p.add_argument("--eval-at-episodes", type=int, default=None, metavar="N",
                   help=f"test episodes per --eval-at evaluation, <= --episodes: the final evaluation's first N "
                        f"(default: the sweep folder's, else {EVAL_AT_EPISODES})")
    add_shared(p, ["--highd-dir"], {"--highd-dir": {"help": "for --scenarios highd: " + ARGUMENTS["--highd-dir"]["help"]}})
    p.add_argument("--highd-speed-scale", type=float, default=None, metavar="S",
                   help=field_docs(SweepConfig)["highd_speed_scale"])
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="where runs execute (default: local)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel runs (default: the number of CPU cores); with Ray and no address, the local "
                        "Ray instance's CPUs")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster ('auto' or HOST:PORT)")
    p.add_argument("--one-process-per-run", action="store_true",
                   help="train every (method, seed) in its own process (default: the seeds of each HPA-MoEC-family "
                        "method train as one population in one process; same run folders)")
    p.add_argument("--retry-failed", action="store_true",
                   help="accept settings that differ from the folder's sweep.json when every run they change is "
                        "unfinished (failed or interrupted): those runs start over with the new settings; finished "
                        "runs keep their settings check")
    add_shared(p, ["--set", "--env-set", "--checkpoint-every", "--device", "--engine", "--torch-threads", "--debug"], {
        "--set": {"metavar": "[METHOD:]KEY=VALUE",
                  "help": "agent config override for every learning method, or for one with METHOD:KEY=VALUE "
                          "(repeatable)"},
        "--checkpoint-every": {"help": ARGUMENTS["--checkpoint-every"]["help"] + "; interrupted runs resume from "
                                                                                 "the last"},
        "--device": {"help": "torch device for training (default: %(default)s)"},
        "--engine": {"help": "traffic engine for training and the sim scenario: 'ours' (default) or 'highway-env' "
                             "(same MDP on highway-env; slow; docs/engines.md)"},
        "--torch-threads": {"default": None, "help": "torch/OpenMP threads per worker process (default 1: two "
                            "sweeps at 2 threads each on 2 cores trained 7x slower, docs/performance.md; 0 = "
                            "torch's default)"}})


def run(args: argparse.Namespace) -> int:
    try:
        cfg = SweepConfig.from_args(args)
        tracker = sweep(cfg)
    except SweepStopped as stopped:  # SIGTERM / Ctrl-C: the workers are ended; one line, 128 + signal
        print(stopped, file=sys.stderr, flush=True)
        return stopped.exit_code
    if args.set_ and not any(method_spec(m).learns for m in cfg.methods):  # said, not silently dropped
        print(f"hpamoec sweep: note: --set was not used: it changes the learning methods' configs and this sweep "
              f"has none ({', '.join(cfg.methods)}; the rule driver runs at its defaults)", file=sys.stderr)
    if tracker.failed:
        lines = [f"  {m}/seed{s}: see {log}" for m, s, log in tracker.failed]
        print(f"hpamoec sweep: {len(tracker.failed)} of {tracker.total} runs failed:\n" + "\n".join(lines)
              + "\nfix the cause and re-run the same command to resume (add --retry-failed when the fix changes "
                "--set / --env-set or other settings)", file=sys.stderr)
        return 1
    print(f"sweep {args.out}: all runs finished; make the report with: hpamoec report {args.out}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--worker":
        if len(sys.argv) != 5:
            print("usage: python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD SEED[,SEED...]", file=sys.stderr)
            sys.exit(2)
        from hpamoec.experiments.worker import worker_main

        sys.exit(worker_main(sys.argv[2:]))
    from hpamoec.cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))

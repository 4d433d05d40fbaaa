"""``hpamoec sweep``: train and evaluate methods x seeds, on local worker processes or on Ray.

Layout of a sweep folder (docs/experiments.md; the report and other tools rely on it)::

    RUNS_DIR/
      sweep.json                       the sweep's settings (methods, seeds, steps, preset, env config, ...)
      <method>/seed<S>/                a run folder of ``hpamoec.experiments.train.train(..., out=this)``
      <method>/seed<S>/done.json       written atomically once training reached the sweep's step count
      <method>/seed<S>/eval/<scenario>.csv / .json   per-episode metrics / summary of the final checkpoint
      <method>/seed<S>/eval/steps/sim_<M>.csv / .json  the same for the step checkpoint of --eval-at milestone M
      <method>/seed<S>/train.log       stdout and stderr of the run's worker process (a progress line every 30 s, echoed by the sweep)

Each (method, seed) is one *run*: train (or resume from ``checkpoints/latest.pt``, or skip when
``done.json`` exists), then evaluate the final checkpoint on every scenario whose CSV is missing
(or, for ``highd``, was replayed at another ``--highd-speed-scale``), and (``--eval-at``) the step
checkpoint of every training-budget milestone on ``sim`` (:func:`evaluate_milestones`).
Runs execute in worker processes (``python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD
SEEDS``): by default the seeds of each HPA-MoEC-family method are one process that trains them as
one population (:func:`run_group`, agents/population.py), every other run its own process
(:func:`run_one`); ``--one-process-per-run`` gives every run its own. A crash only loses its own
process's runs, and re-running the same command continues where it stopped. Stopping a local
sweep (SIGTERM to its process, or Ctrl-C) ends its workers too (:func:`execute`), so none is left
holding its run folders.

Every run is evaluated on the same test episodes (episode k starts from seed ``eval_seed + k``),
so differences between seeds come from training only. The rule-based driver (``rule``) has no
training and is deterministic: it has one run, ``rule/seed0``, with eval files only.
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from hpamoec.agents.methods import METHODS, method_spec, override_note
from hpamoec.agents.resources import MAX_ROADS, MAX_STEPS
from hpamoec.experiments.cli_args import ARGUMENTS, STEPS_ROUNDING, add_shared, refuse_flag_keys
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED  # one default for every evaluation
from hpamoec.utils.config import doc, field_docs, parse_env_overrides, refuse_quoted_number, require_at_least
from hpamoec.utils.extras import install_hint
from hpamoec.utils.progress import fmt_time, is_progress_line
from hpamoec.utils.runlog import describe_diff, refuse_foreign_folder, settings_diff

SWEEP_FILE = "sweep.json"
DONE_FILE = "done.json"
LOG_FILE = "train.log"
SCENARIOS = ("sim", "highd")

RULE_SEEDS = (0,)  # the rule driver is deterministic: one run on the shared test episodes
LOG_PROGRESS_SECONDS = 30  # seconds between a worker's progress lines in its train.log and the sweep's output
EVAL_AT_EPISODES = 100  # test episodes per --eval-at evaluation unless given
HIGHD_SPEED_SCALE = 1.0  # the highd scenario's replay speed unless given: real speed (docs/highd.md)
STEP_EVAL_DIR = Path("eval") / "steps"  # RUN/eval/steps/sim_{m:08d}.csv / .json: --eval-at milestone m

# settings that define the runs' contents: a re-run into the same folder must agree on them
IDENTITY_KEYS = ("preset", "recipe", "eval_every", "val_episodes", "steps", "num_envs", "episodes", "eval_seed", "env_overrides", "checkpoint_every",
                 "engine")
# what two sweep folders must share for `hpamoec report` to merge them: the identity keys, the
# evaluation-only settings that decide which test episodes a run's numbers come from, and each
# method's --set overrides (compared for the methods both folders plan: :func:`comparable_diff`)
COMPARABLE_KEYS = (*IDENTITY_KEYS, "eval_at", "eval_at_episodes", "highd_speed_scale", "overrides")
# what decides which test episodes a run's final numbers come from: sweeps compared seed by seed
# (`hpamoec compare`, paired differences) must share them (the highd recordings' folder too, which
# compare cannot check: its path is spelled as each sweep was given it)
PAIRED_KEYS = ("episodes", "eval_seed", "env_overrides", "engine", "highd_speed_scale")
# what a sweep.json written before --recipe and validation existed ran with
OLD_SWEEP_DEFAULTS = {"recipe": "paper", "eval_every": 0, "val_episodes": 20}


def setting_of(settings: Mapping[str, Any], key: str) -> Any:
    """One sweep setting by its :func:`comparable_diff` key (an old sweep.json counts with
    :data:`OLD_SWEEP_DEFAULTS`); ``overrides.<method>``: that method's ``--set`` overrides (``{}``
    without any), None when the sweep does not plan the method."""
    full = {**OLD_SWEEP_DEFAULTS, **settings}
    if key.startswith("overrides."):
        method = key.split(".", 1)[1]
        return (full.get("overrides") or {}).get(method, {}) if method in (full.get("methods") or ()) else None
    return full.get(key)


def comparable_diff(a: Mapping[str, Any], b: Mapping[str, Any],
                    keys: Sequence[str] = COMPARABLE_KEYS) -> list[tuple[str, Any, Any]]:
    """``(key, a's, b's)`` for each of ``keys`` on which two sweeps' settings differ (as
    :func:`setting_of` reads them). With :data:`COMPARABLE_KEYS`: empty when their runs may be
    reported together (``hpamoec report A B``) or exported into one folder; with
    :data:`PAIRED_KEYS`: empty when their seeds may be paired (``hpamoec compare``). ``overrides``
    (per-method ``--set``) is compared method by method, for the methods both sweeps plan (a folder
    of the baselines only may join one of every method); its entries are keyed ``overrides.<method>``."""
    names = [k for k in keys if k != "overrides"]
    if "overrides" in keys:
        names += [f"overrides.{m}" for m in METHODS if m in set(a.get("methods") or ()) & set(b.get("methods") or ())]
    return settings_diff({k: setting_of(a, k) for k in names}, {k: setting_of(b, k) for k in names}, names)


# ---------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------
def parse_seeds(text: str) -> list[int]:
    """``"0-5"`` -> [0..5]; ``"0,2,7"`` and mixes ``"0-2,9"`` too."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                lo, hi = part.split("-", 1) if not part.startswith("-") else (part, "")
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"--seeds {text!r}: expected integers and ranges like '0-5' or '0,2,7'") from None
    if not seeds:
        raise ValueError(f"--seeds {text!r}: no seed given")
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds {text!r}: seeds must be >= 0")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise ValueError(f"--seeds {text!r}: seed {twice[0]} is given twice; give each seed once")
    return sorted(seeds)


def parse_eval_at(text: str | None) -> tuple[int, ...] | None:
    """``--eval-at 20000,50000`` -> (20000, 50000); ``none`` -> () (no milestones); None -> None
    (the sweep folder's). The rules (>= 1, <= --steps, sorted, unique) are :func:`check_eval_at`'s."""
    if text is None:
        return None
    if text.strip().lower() == "none":
        return ()
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise ValueError(f"--eval-at {text!r}: expected training budgets as integers, e.g. 20000,50000,100000 "
                         f"(or 'none')") from None
    if not values:
        raise ValueError(f"--eval-at {text!r}: no budget given (e.g. 20000,50000,100000, or 'none')")
    return values


def check_eval_at(eval_at: Sequence[int], steps: int) -> None:
    """--eval-at budgets: integers in [1, --steps], sorted and unique (one-line ValueError naming the flag)."""
    shown = ",".join(str(v) for v in eval_at)
    for v in eval_at:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"--eval-at {shown}: {v!r} is not an integer number of transitions")
        if not 1 <= v <= int(steps):
            raise ValueError(f"--eval-at {shown}: {v} is outside [1, --steps {steps}] (training transitions)")
    if list(eval_at) != sorted(set(eval_at)):
        raise ValueError(f"--eval-at {shown}: the budgets must be sorted and unique")


def parse_methods(text: str | None) -> list[str]:
    """Comma-separated method names (``all`` or no flag: every method), in METHODS order; an empty
    list (``--methods ""``, ``--methods ,``) is refused rather than read as all."""
    if text is None or text.strip() == "all":
        return list(METHODS)
    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise ValueError(f"--methods {text!r}: no method given; name some of {', '.join(METHODS)} or 'all'")
    for m in names:
        method_spec(m)  # ValueError naming the known methods
    return [m for m in METHODS if m in names]


def parse_method_overrides(items: Sequence[str] | None, methods: Sequence[str]) -> dict[str, dict[str, str]]:
    """``--set key=value`` (every learning method) or ``--set METHOD:key=value`` (that method only)
    -> ``{method: {key: value}}`` for the learning methods of the sweep. A method's own value wins
    over a plain one, whatever their order; a key given twice in the same scope is refused."""
    learners = [m for m in methods if method_spec(m).learns]
    plain: dict[str, str] = {}
    scoped: dict[str, dict[str, str]] = {m: {} for m in learners}
    for item in items or []:
        scope, text = None, item
        head = item.split("=", 1)[0]
        if ":" in head:
            scope, text = item.split(":", 1)
            scope = scope.strip()
            method_spec(scope)
        if "=" not in text:
            raise ValueError(f"--set {item!r} must look like key=value or METHOD:key=value")
        key, value = (s.strip() for s in text.split("=", 1))
        if not key:
            raise ValueError(f"--set {item!r}: empty key")
        refuse_quoted_number("--set", key, value)
        if scope is not None and scope not in scoped:
            raise ValueError(f"--set {item!r}: method {scope!r} is not a learning method of this sweep "
                             f"({', '.join(learners) or 'none'})")
        where = scoped[scope] if scope is not None else plain
        if key in where:
            raise ValueError(f"--set {(scope + ':') if scope else ''}{key} is given twice ({where[key]!r}, then "
                             f"{value!r}); give it once")
        where[key] = value
    return {m: {**plain, **scoped[m]} for m in learners}


def validate_overrides(overrides: Mapping[str, Mapping[str, str]], preset: str,
                       env_overrides: Mapping[str, Any] | None = None, recipe: str = "paper") -> list[str]:
    """Resolve every method's config and env config now (one omega included), so an unknown key or a
    bad value fails before any run starts; returns the notes of keys a method never reads."""
    notes = []
    for method, over in overrides.items():
        refuse_flag_keys(over)
        try:
            agent_cfg, _ = method_spec(method).resolve(preset, dict(over), env_overrides, recipe)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{method}: {exc} (use --set METHOD:key=value for a key only some methods have)") from None
        notes.append(override_note(method, agent_cfg, over))
    if env_overrides and not overrides:  # only the rule driver: still check the env keys here
        from hpamoec.experiments.train import resolved_env_config

        resolved_env_config("rule", env_overrides)
    return [n for n in notes if n]


# ---------------------------------------------------------------------------------------------
# the sweep's settings and its runs
# ---------------------------------------------------------------------------------------------
def run_dir_of(runs_dir: str | Path, method: str, seed: int) -> Path:
    return Path(runs_dir) / method / f"seed{int(seed)}"


def runs_of(settings: Mapping[str, Any]) -> list[tuple[str, int]]:
    """The (method, seed) runs of a sweep, methods in METHODS order."""
    out = []
    for m in settings["methods"]:
        seeds = RULE_SEEDS if not method_spec(m).learns else settings["seeds"]
        out.extend((m, int(s)) for s in seeds)
    return out


def trained_steps(run_dir: Path) -> int | None:
    """The transitions ``done.json`` records (the run's final ``num_timesteps``); None without a readable one."""
    path = Path(run_dir) / DONE_FILE
    if not path.exists():
        return None
    try:
        return int(json.loads(path.read_text()).get("num_timesteps", -1))
    except (json.JSONDecodeError, ValueError, TypeError, AttributeError):
        return None


def is_trained(run_dir: Path, steps: int) -> bool:
    """``done.json`` exists and records at least ``steps`` transitions."""
    n = trained_steps(run_dir)
    return n is not None and n >= int(steps)


def milestone_csv(run_dir: Path, milestone: int) -> Path:
    """``RUN/eval/steps/sim_{milestone:08d}.csv``: the sim evaluation of --eval-at budget ``milestone``."""
    return Path(run_dir) / STEP_EVAL_DIR / f"sim_{int(milestone):08d}.csv"


def milestones_to_evaluate(settings: Mapping[str, Any], final_steps: int) -> list[int]:
    """The --eval-at budgets below the run's final ``num_timesteps``: each gets its own evaluation
    of a step checkpoint. A budget equal to it has none: its results are the first
    ``eval_at_episodes`` episodes of ``eval/sim.csv`` (same seeded episodes; docs/experiments.md)."""
    return [int(m) for m in settings.get("eval_at") or () if int(m) < int(final_steps)]


def eval_at_episodes(settings: Mapping[str, Any]) -> int:
    return int(settings.get("eval_at_episodes") or EVAL_AT_EPISODES)


def highd_speed_scale(settings: Mapping[str, Any]) -> float:
    """The highd scenario's slow-motion factor (``ReplayConfig.speed_scale``; sweep.json's
    ``highd_speed_scale``, 1.0 = real speed in a folder from before the setting)."""
    value = settings.get("highd_speed_scale")
    return HIGHD_SPEED_SCALE if value is None else value  # checked by ReplayConfig (_highd_replay)


def _summary_field(csv_path: Path, key: str, missing: Any = None) -> Any:
    """``key`` of the JSON summary beside an evaluation CSV (``missing`` when the JSON lacks it);
    None when the CSV or a readable JSON object is missing."""
    if not csv_path.exists():
        return None
    try:
        summary = json.loads(csv_path.with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError, ValueError):
        return None
    return summary.get(key, missing) if isinstance(summary, dict) else None


def _milestone_current(csv_path: Path, episodes: int) -> bool:
    """The milestone's CSV exists and its JSON records ``episodes`` test episodes (another count,
    from an earlier --eval-at-episodes, is evaluated again)."""
    try:
        return int(_summary_field(csv_path, "episodes")) == int(episodes)
    except (ValueError, TypeError):
        return False


def final_csv(run_dir: Path, scenario: str, which: str = "latest") -> Path:
    """``RUN/eval/<scenario>.csv``: the evaluation of the run's final checkpoint on ``scenario``;
    ``which="best"``: ``RUN/eval/<scenario>_best.csv``, its best validation's (checkpoints/best.pt)."""
    return Path(run_dir) / "eval" / (f"{scenario}.csv" if which == "latest" else f"{scenario}_{which}.csv")


def tested_checkpoints(settings: Mapping[str, Any], method: str) -> list[str]:
    """The checkpoints a finished run is tested with: the final one, and the best validation's
    when the sweep validates more than once per run (docs/experiments.md, "Validation and the best
    checkpoint")."""
    every = int(settings.get("eval_every") or 0)
    # with one validation (at the end: eval_every >= steps) best.pt is the final checkpoint itself
    selects = method_spec(method).learns and 0 < every < int(settings["steps"])
    return ["latest", "best"] if selects else ["latest"]


def _final_current(run_dir: Path, scenario: str, settings: Mapping[str, Any], which: str = "latest") -> bool:
    """The final evaluation's CSV and its JSON summary exist (evaluate writes the JSON after the
    CSV, so a test killed between the two is run again) and, for ``highd``, the JSON records the
    sweep's ``highd_speed_scale`` as ``speed_scale`` (another scale, from an earlier
    --highd-speed-scale, is evaluated again; a JSON without the key is from before the setting,
    when the sweep replayed at real speed, 1.0)."""
    path = final_csv(run_dir, scenario, which)
    if scenario != "highd":
        return _summary_field(path, "episodes", missing=0) is not None
    try:
        return float(_summary_field(path, "speed_scale", HIGHD_SPEED_SCALE)) == highd_speed_scale(settings)
    except (ValueError, TypeError):
        return False


def missing_tests(run_dir: Path, method: str, settings: Mapping[str, Any]) -> list[str]:
    """The tests a run still lacks for the sweep: ``sim@M`` (an --eval-at milestone below its
    final step count, for a learning method), ``<scenario>`` (its final checkpoint's) and
    ``<scenario>_best`` (its best validation checkpoint's)."""
    run_dir = Path(run_dir)
    missing = []
    if method_spec(method).learns:
        n = eval_at_episodes(settings)
        missing += [f"sim@{m}" for m in milestones_to_evaluate(settings, trained_steps(run_dir) or 0)
                    if not _milestone_current(milestone_csv(run_dir, m), n)]
    missing += [sc if which == "latest" else f"{sc}_{which}" for sc in settings["scenarios"]
                for which in tested_checkpoints(settings, method) if not _final_current(run_dir, sc, settings, which)]
    return missing


def _unreadable_json(path: Path) -> bool:
    """``path`` exists but holds no JSON object (random bytes, a cut write, a hand edit)."""
    if not path.is_file():
        return False
    try:
        return not isinstance(json.loads(path.read_text()), dict)
    except (OSError, ValueError):  # json.JSONDecodeError and UnicodeDecodeError are ValueErrors
        return True


def damaged_files(run_dir: Path, method: str, settings: Mapping[str, Any]) -> list[str]:
    """The run's bookkeeping files that exist but cannot be read (relative to ``run_dir``):
    ``done.json`` (then the run looks untrained) and the JSON summaries of the tests
    :func:`missing_tests` lists (then the test looks missing); the sweep redoes both, a report and
    ``hpamoec status`` say "damaged" rather than "missing"."""
    run_dir = Path(run_dir)
    files = [run_dir / DONE_FILE]
    for test in missing_tests(run_dir, method, settings):
        if test.startswith("sim@"):
            files.append(milestone_csv(run_dir, int(test[4:])).with_suffix(".json"))
        else:
            scenario, _, which = test.partition("_")
            files.append(final_csv(run_dir, scenario, which or "latest").with_suffix(".json"))
    return [str(f.relative_to(run_dir)) for f in files if _unreadable_json(f)]


def is_finished(run_dir: Path, method: str, settings: Mapping[str, Any]) -> bool:
    """Trained (or the rule driver), every scenario's evaluation CSV present and, for a learning
    method, every --eval-at milestone below its final step count evaluated (:func:`missing_tests`)."""
    if method_spec(method).learns and not is_trained(Path(run_dir), settings["steps"]):
        return False
    return not missing_tests(run_dir, method, settings)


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
    only evaluates ``eval/highd.*`` again (:func:`_final_current`).
    """
    from hpamoec.utils.io import atomic_write_json

    path = runs_dir / SWEEP_FILE
    reset: tuple[dict[str, Any], set[str], str] | None = None
    if path.exists():
        old = {**OLD_SWEEP_DEFAULTS, **load_settings(runs_dir)}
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
        merged = dict(new)
        merged["methods"] = [m for m in METHODS if m in set(old.get("methods", [])) | set(new["methods"])]
        merged["seeds"] = sorted(set(old.get("seeds", [])) | set(new["seeds"]))
        merged["scenarios"] = [s for s in SCENARIOS if s in set(old.get("scenarios", [])) | set(new["scenarios"])]
        merged["overrides"] = {**old_over, **new["overrides"]}
        merged["created"] = old.get("created", new["created"])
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
    _highd_replay(merged, f"{path} highd_speed_scale")  # a hand-edited folder value fails here, in one line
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


def load_settings(runs_dir: str | Path) -> dict[str, Any]:
    from hpamoec.utils.runlog import read_run_config

    path = Path(runs_dir) / SWEEP_FILE
    if not path.exists():
        raise FileNotFoundError(f"{runs_dir} has no {SWEEP_FILE} (not a sweep folder made by `hpamoec sweep`)")
    settings = read_run_config(path, required=("methods", "seeds", "steps", "scenarios"))
    check_settings_types(settings, path)
    return settings


#: the integer settings of sweep.json (``None`` allowed for the optional ones), and its lists of integers
SETTINGS_INTS = ("steps", "num_envs", "episodes", "eval_seed", "eval_num_envs", "eval_every", "val_episodes",
                 "eval_at_episodes")
SETTINGS_OPTIONAL_INTS = ("checkpoint_every", "torch_threads")
SETTINGS_INT_LISTS = ("seeds", "eval_at", "rule_seeds")


def check_settings_types(settings: Mapping[str, Any], path: Path) -> None:
    """A one-line ValueError naming ``path``, the key and its value for a sweep.json whose integer
    settings are not integers (e.g. ``"episodes": "many"``, a hand edit); keys it lacks are not checked."""
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    for key in (*SETTINGS_INTS, *SETTINGS_OPTIONAL_INTS):
        v = settings.get(key)
        if key in settings and not is_int(v) and not (v is None and key in SETTINGS_OPTIONAL_INTS):
            raise ValueError(f"{path}: {key} = {v!r} is not an integer (sweep.json holds what `hpamoec sweep` "
                             f"wrote: restore it)")
    for key in SETTINGS_INT_LISTS:
        v = settings.get(key)
        if key in settings and not (isinstance(v, list) and all(is_int(x) for x in v)):
            raise ValueError(f"{path}: {key} = {v!r} is not a list of integers (sweep.json holds what `hpamoec "
                             f"sweep` wrote: restore it)")


# ---------------------------------------------------------------------------------------------
# one run (inside its worker process)
# ---------------------------------------------------------------------------------------------
def _say(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _eval_env_config(run_dir: Path, method: str, settings: Mapping[str, Any], agent: Any = None) -> dict[str, Any]:
    if not method_spec(method).learns:
        return dict(settings.get("env_overrides") or {})
    from hpamoec.agents.registry import run_env_config

    env_config, note = run_env_config(run_dir / "checkpoints" / "latest.pt", agent)
    if note:
        _say(f"{method}/seed{run_dir.name[4:]}: note: {note}")
    return env_config


def _write_done(run_dir: Path, n: int, steps: int, how: str, t0: float, members: int = 1) -> None:
    """done.json; ``members``: the population's size (its members share the wall time ``seconds``)."""
    from hpamoec.utils.io import atomic_write_json

    if n < steps:
        raise RuntimeError(f"training stopped at {n} of {steps} transitions")
    atomic_write_json(run_dir / DONE_FILE, {"num_timesteps": n, "steps": steps, "how": how,
                                           "seconds": time.perf_counter() - t0, "members": int(members),
                                           "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})


def _set_threads(settings: Mapping[str, Any]) -> None:
    """A worker runs torch at the sweep's ``torch_threads`` (the rule of every command, utils/device.py)."""
    from hpamoec.utils.device import set_torch_threads

    set_torch_threads(settings.get("torch_threads"), "sweep.json torch_threads")


def _train_kwargs(settings: Mapping[str, Any], method: str) -> dict[str, Any]:
    """The keyword arguments of ``train``/``train_population`` a sweep gives every fresh run of
    ``method``: a run with no checkpoint starts clean (``overwrite``: the sweep owns its folders)."""
    return {"preset": settings["preset"], "recipe": settings.get("recipe", "paper"),
            "eval_every": int(settings.get("eval_every", 0)), "val_episodes": int(settings.get("val_episodes", 20)),
            "steps": int(settings["steps"]), "num_envs": int(settings["num_envs"]),
            "overrides": settings["overrides"].get(method, {}), "env_overrides": settings.get("env_overrides") or {},
            "checkpoint_every": settings.get("checkpoint_every"), "device": settings.get("device", "auto"),
            "progress": True, "engine": settings.get("engine", "ours"), "overwrite": True}


def run_one(runs_dir: str | Path, method: str, seed: int) -> dict[str, Any]:
    """Train (or resume, or skip) and evaluate one run of a sweep folder; returns what it did."""
    from hpamoec.utils.runlog import claim_run_dir

    runs_dir = Path(runs_dir)
    settings = load_settings(runs_dir)
    with claim_run_dir(run_dir_of(runs_dir, method, seed)):  # one writer per run folder (utils/runlog.py)
        return _run_one(runs_dir, settings, method, seed)


def _run_one(runs_dir: Path, settings: Mapping[str, Any], method: str, seed: int) -> dict[str, Any]:
    spec = method_spec(method)
    run_dir = run_dir_of(runs_dir, method, seed)
    steps = int(settings["steps"])
    did: dict[str, Any] = {"method": method, "seed": seed, "trained": "skipped", "evaluated": []}
    _set_threads(settings)

    if spec.learns:
        from hpamoec.experiments.train import resume, train

        if is_trained(run_dir, steps):
            _say(f"{method}/seed{seed}: trained already ({DONE_FILE}), skipping training")
        else:
            t0 = time.perf_counter()
            if (run_dir / "checkpoints" / "latest.pt").exists():
                _say(f"{method}/seed{seed}: resuming from checkpoints/latest.pt up to {steps} transitions")
                agent, _ = resume(run_dir, steps=steps, device=settings.get("device"), progress=True)
                did["trained"] = "resumed"
            else:  # a run that died before its first checkpoint starts clean (the sweep owns its folders)
                _say(f"{method}/seed{seed}: training {steps} transitions ({settings['preset']} preset, "
                     f"B = {settings['num_envs']})")
                agent, _ = train(method, seed=int(seed), out=run_dir, **_train_kwargs(settings, method))
                did["trained"] = "trained"
            n = int(agent.num_timesteps)
            _write_done(run_dir, n, steps, did["trained"], t0)
            _say(f"{method}/seed{seed}: training done ({n} transitions, {time.perf_counter() - t0:.1f} s)")
    did["evaluated"] = _evaluate_run(runs_dir, settings, method, seed)
    return did


def run_group(runs_dir: str | Path, method: str, seeds: Sequence[int]) -> dict[str, Any]:
    """:func:`run_one` of several seeds of one method, training them as populations
    (agents/population.py): the seeds still to train are grouped by the step of their latest
    checkpoint (none: a fresh start, clean as in ``run_one``), each group trains (or resumes) as one
    population, then every seed is evaluated. Each seed's folder is what ``run_one`` writes, and
    is claimed for the whole task (utils/runlog.py)."""
    import contextlib

    from hpamoec.utils.runlog import claim_run_dir

    runs_dir = Path(runs_dir)
    settings = load_settings(runs_dir)
    with contextlib.ExitStack() as stack:
        for s in seeds:  # one writer per run folder, each held until its evaluation is written
            stack.enter_context(claim_run_dir(run_dir_of(runs_dir, method, s)))
        return _run_group(runs_dir, settings, method, seeds)


def _run_group(runs_dir: Path, settings: Mapping[str, Any], method: str, seeds: Sequence[int]) -> dict[str, Any]:
    from hpamoec.experiments.train import resume_population, train_population
    from hpamoec.utils.runlog import latest_checkpoint_step

    steps = int(settings["steps"])
    dirs = {int(s): run_dir_of(runs_dir, method, s) for s in seeds}
    _set_threads(settings)
    groups: dict[int | None, list[int]] = {}
    for s, d in dirs.items():
        if is_trained(d, steps):
            _say(f"{method}/seed{s}: trained already ({DONE_FILE}), skipping training")
            continue
        groups.setdefault(latest_checkpoint_step(d), []).append(s)
    did: dict[str, Any] = {"method": method, "seeds": list(dirs), "trained": {}, "evaluated": {}}
    for at, group in groups.items():
        names = ", ".join(f"seed{s}" for s in group)
        t0 = time.perf_counter()
        if at is None:  # runs that died before their first checkpoint start clean (the sweep owns its folders)
            _say(f"{method}/{names}: training {steps} transitions as one population of {len(group)} "
                 f"({settings['preset']} preset, B = {settings['num_envs']} each)")
            pop, _ = train_population(method, group, [dirs[s] for s in group], **_train_kwargs(settings, method))
            how = "trained"
        else:
            _say(f"{method}/{names}: resuming from checkpoints/latest.pt (step {at}) up to {steps} transitions "
                 f"as one population")
            pop, _ = resume_population([dirs[s] for s in group], steps=steps, device=settings.get("device"),
                                        progress=True)
            how = "resumed"
        for s in group:
            _write_done(dirs[s], int(pop.num_timesteps), steps, how, t0, members=len(group))
            did["trained"][s] = how
        _say(f"{method}/{names}: training done ({pop.num_timesteps} transitions each, "
             f"{time.perf_counter() - t0:.1f} s)")
    for s in dirs:
        did["evaluated"][s] = _evaluate_run(runs_dir, settings, method, s)
    return did


def _evaluate_run(runs_dir: Path, settings: Mapping[str, Any], method: str, seed: int) -> list[str]:
    """Evaluate one run's final checkpoint on every scenario whose CSV is missing, then its
    --eval-at milestones (the final agent, with its replay buffer, is released before those)."""
    return _evaluate_final(runs_dir, settings, method, seed) + evaluate_milestones(runs_dir, settings, method, seed)


def step_checkpoints(run_dir: Path) -> dict[int, Path]:
    """``{step: path}`` of a run's ``checkpoints/step_XXXXXXXX.pt`` (networks only), by step."""
    import re

    found = {}
    for path in (Path(run_dir) / "checkpoints").glob("step_*.pt"):
        match = re.fullmatch(r"step_(\d+)\.pt", path.name)
        if match:
            found[int(match.group(1))] = path
    return dict(sorted(found.items()))


def checkpoint_for_milestone(run_dir: Path, milestone: int) -> tuple[int, Path]:
    """The step checkpoint of --eval-at budget ``milestone``: the one with the smallest step >= it."""
    kept = step_checkpoints(run_dir)
    later = [step for step in kept if step >= int(milestone)]
    if not later:
        shown = ", ".join(str(k) for k in kept) or "none"
        raise ValueError(f"{run_dir}: no step checkpoint at or after --eval-at milestone {milestone} in checkpoints/ "
                         f"(steps kept: {shown}); the milestone needs checkpoints/step_*.pt along training: train with "
                         f"--checkpoint-every N > 0 (at most the milestones' spacing) and save_step_checkpoints=true "
                         f"into a new --out, or leave {milestone} out of --eval-at")
    return later[0], kept[later[0]]


def evaluate_milestones(runs_dir: Path, settings: Mapping[str, Any], method: str, seed: int) -> list[str]:
    """--eval-at: evaluate the step checkpoint of every milestone m below the run's final step count
    (:func:`checkpoint_for_milestone`) on ``sim`` with the final evaluation's env config, engine,
    eval seed and roads, ``eval_at_episodes`` episodes, into ``eval/steps/sim_{m:08d}.csv`` / ``.json``
    (``num_timesteps``: the checkpoint's step; ``milestone``: m). Milestone files of the current
    episode count are skipped. Step checkpoints hold networks only: no replay buffer is loaded."""
    from hpamoec.agents.registry import load_agent
    from hpamoec.experiments.evaluate import checkpoint_field, evaluate, format_summary

    spec = method_spec(method)
    if not spec.learns or not settings.get("eval_at"):
        return []
    run_dir = run_dir_of(runs_dir, method, seed)
    final = trained_steps(run_dir)
    if final is None:
        raise RuntimeError(f"{run_dir}: no readable {DONE_FILE}; milestones are evaluated after training")
    episodes, env_cfg, done = eval_at_episodes(settings), None, []
    for m in milestones_to_evaluate(settings, final):
        out = milestone_csv(run_dir, m)
        if _milestone_current(out, episodes):
            _say(f"{method}/seed{seed}: {out.relative_to(run_dir)} exists, skipping")
            continue
        step, ckpt = checkpoint_for_milestone(run_dir, m)
        agent = load_agent(ckpt, env=None, device="cpu")
        if env_cfg is None:
            env_cfg = _eval_env_config(run_dir, method, settings, agent)
        extra = {"checkpoint": checkpoint_field(ckpt, run_dir),
                 "num_timesteps": int(agent.num_timesteps),
                 "milestone": int(m), "run_seed": int(seed)}
        res = evaluate(agent, method, env_cfg, episodes=episodes, seed=int(settings["eval_seed"]),
                       num_envs=int(settings.get("eval_num_envs", 16)), scenario="sim", progress=True, out=out,
                       extra=extra, engine=settings.get("engine", "ours"))
        del agent
        print(format_summary(res["summary"], f"{spec.label} on sim at milestone {m} (checkpoint step {step}, "
                                             f"{res['seconds']:.1f} s)"), flush=True)
        done.append(f"sim@{m}")
    return done


def _evaluate_final(runs_dir: Path, settings: Mapping[str, Any], method: str, seed: int) -> list[str]:
    """Evaluate one run's final checkpoint on every scenario whose CSV is missing (or, for highd,
    was replayed at another speed scale than the sweep's ``highd_speed_scale``: :func:`_final_current`)."""
    from hpamoec.experiments.evaluate import checkpoint_field, evaluate, format_summary

    spec = method_spec(method)
    run_dir = run_dir_of(runs_dir, method, seed)
    done = []
    for which in tested_checkpoints(settings, method):
        agent = None
        for scenario in settings["scenarios"]:
            out = final_csv(run_dir, scenario, which)
            name = out.name
            if _final_current(run_dir, scenario, settings, which):
                _say(f"{method}/seed{seed}: eval/{name} exists, skipping")
                continue
            if out.exists():
                was = _summary_field(out, "speed_scale", HIGHD_SPEED_SCALE)
                why = "has no readable JSON summary" if was is None else f"was replayed at speed scale {was}"
                _say(f"{method}/seed{seed}: eval/{name} {why}, evaluating it again at speed scale "
                     f"{highd_speed_scale(settings)} (--highd-speed-scale)")
            ckpt = run_dir / "checkpoints" / f"{which}.pt"
            if agent is None:
                if not spec.learns:  # a rule-based driver (rule, rule-hybrid): nothing to load
                    agent = spec.build(None)
                else:
                    from hpamoec.agents.registry import load_agent

                    agent = load_agent(ckpt, env=None, device="cpu")
            env_cfg = _eval_env_config(run_dir, method, settings, agent)
            extra = {"checkpoint": checkpoint_field(ckpt, run_dir) if spec.learns else None,
                     "num_timesteps": int(agent.num_timesteps), "run_seed": int(seed)}
            highd = None
            if scenario == "highd":
                highd = {"highd_dir": settings["highd_dir"], "replay": _highd_replay(settings, "highd_speed_scale")}
                extra["speed_scale"] = highd["replay"].speed_scale
            res = evaluate(agent, method, env_cfg, episodes=int(settings["episodes"]), seed=int(settings["eval_seed"]),
                           num_envs=int(settings.get("eval_num_envs", 16)), scenario=scenario, progress=True, out=out,
                           extra=extra, highd=highd, engine=settings.get("engine", "ours"))
            label = f"{spec.label} ({which} checkpoint)" if which != "latest" else spec.label
            print(format_summary(res["summary"], f"{label} on {scenario} ({res['seconds']:.1f} s)"), flush=True)
            done.append(scenario if which == "latest" else f"{scenario}_{which}")
    return done


def _highd_replay(settings: Mapping[str, Any], flag: str):
    """The highd scenario's ``ReplayConfig`` at the sweep's ``highd_speed_scale``, built as
    ``hpamoec evaluate --speed-scale`` builds it (:func:`hpamoec.experiments.evaluate.replay_config`)."""
    from hpamoec.experiments.evaluate import replay_config

    return replay_config(highd_speed_scale(settings), flag)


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


def worker_main(argv: Sequence[str]) -> int:
    """``python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD SEED[,SEED...]`` (stdout = the
    log): one seed runs alone (:func:`run_one`), several as populations (:func:`run_group`)."""
    runs_dir, method, seeds = argv[0], argv[1], [int(x) for x in argv[2].split(",")]
    t0 = time.perf_counter()
    try:
        did = run_one(runs_dir, method, seeds[0]) if len(seeds) == 1 else run_group(runs_dir, method, seeds)
    except BaseException:  # the traceback is the log's last lines; the exit code marks the failure
        traceback.print_exc()
        sys.stdout.flush()
        return 1
    _say(f"{method}/{','.join(f'seed{s}' for s in seeds)}: finished in {time.perf_counter() - t0:.1f} s ({did})")
    return 0


# ---------------------------------------------------------------------------------------------
# executing runs: local processes or Ray tasks, both through the worker command
# ---------------------------------------------------------------------------------------------
Task = tuple[str, tuple[int, ...]]  # (method, seeds): one worker process


def tasks_of(todo: Sequence[tuple[str, int]], populations: bool = True) -> list[Task]:
    """The worker processes of ``todo``: with ``populations`` the seeds of each HPA-MoEC-family method
    form one task (one population), every other run is its own task."""
    from hpamoec.experiments.train import trains_as_population

    tasks: list[Task] = []
    grouped: dict[str, list[int]] = {}
    for m, s in todo:
        if populations and method_spec(m).learns and trains_as_population(m):
            if m not in grouped:
                grouped[m] = []
                tasks.append((m, ()))
            grouped[m].append(int(s))
        else:
            tasks.append((m, (int(s),)))
    return [(m, tuple(grouped[m]) if m in grouped else seeds) for m, seeds in tasks]


def worker_command(runs_dir: Path, method: str, seeds: int | Sequence[int]) -> list[str]:
    seeds = [seeds] if isinstance(seeds, int) else list(seeds)
    return [sys.executable, "-u", "-m", "hpamoec.experiments.sweep", "--worker", str(runs_dir), method,
            ",".join(str(s) for s in seeds)]


STOP_GRACE_S = 10.0  # seconds a stopped sweep's workers get between SIGTERM and SIGKILL


class WorkersStopped(RuntimeError):
    """A worker was not started: the sweep is stopping."""


def terminate_processes(procs: Sequence[subprocess.Popen], grace: float = STOP_GRACE_S) -> list[subprocess.Popen]:
    """SIGTERM every process of ``procs`` still running, give them ``grace`` seconds (together) to
    exit, SIGKILL the ones left and reap them all; returns the ones that needed SIGKILL."""
    live = [p for p in procs if p.poll() is None]
    for p in live:
        p.terminate()  # a process that exited meanwhile is skipped by Popen
    deadline = time.monotonic() + float(grace)
    killed = []
    for p in live:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            killed.append(p)
    for p in killed:
        p.wait()
    return killed


class WorkerProcesses:
    """The live worker processes of a local sweep, so that a stopped sweep can end them
    (:meth:`stop`); once stopping, no new worker starts (:meth:`popen` raises WorkersStopped)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._live: set[subprocess.Popen] = set()
        self.stopping = False

    def popen(self, cmd: list[str], **kwargs: Any) -> subprocess.Popen:
        with self._lock:  # a stop either sees this process or prevents it
            if self.stopping:
                raise WorkersStopped(f"not started (the sweep is stopping): {' '.join(cmd)}")
            proc = subprocess.Popen(cmd, **kwargs)
            self._live.add(proc)
        return proc

    def forget(self, proc: subprocess.Popen) -> None:
        with self._lock:
            self._live.discard(proc)

    def live(self) -> list[subprocess.Popen]:
        with self._lock:
            return [p for p in self._live if p.poll() is None]

    def stop(self, grace: float = STOP_GRACE_S) -> list[subprocess.Popen]:
        """Start no more workers; terminate the live ones (:func:`terminate_processes`); returns them."""
        with self._lock:
            self.stopping = True
            live = list(self._live)
        terminate_processes(live, grace)
        return live


def _launch(cmd: list[str], log_paths: str | Sequence[str], threads: int, procs: WorkerProcesses | None = None,
            echo: str | None = None) -> int:
    """Run one worker with its output appended to its log(s) (a population task writes every
    member's train.log); returns the exit code. The process is tracked in ``procs`` while it runs,
    so a stopped sweep can terminate it; a worker ended that way gets a last line in its log(s).
    ``echo``: print the worker's progress lines (utils/progress.py) on the sweep's stdout too,
    after ``echo`` (e.g. ``hpa-moec/seed0,seed1``), so the sweep shows each worker's progress."""
    procs = procs if procs is not None else WorkerProcesses()
    env = dict(os.environ)
    if threads:
        for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            env[k] = str(threads)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("TQDM_MININTERVAL", str(LOG_PROGRESS_SECONDS))  # tqdm reads its defaults from TQDM_*
    env.setdefault("HPAMOEC_PROGRESS_SECONDS", str(LOG_PROGRESS_SECONDS))  # the plain progress lines' interval
    paths = [log_paths] if isinstance(log_paths, str) else list(log_paths)
    logs = []
    try:
        for path in paths:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            logs.append(open(path, "ab"))
            logs[-1].write(f"\n===== {time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(cmd)}\n".encode())
            logs[-1].flush()
        proc = procs.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        try:
            assert proc.stdout is not None
            with proc.stdout:
                for line in proc.stdout:  # whole lines (a tqdm redraw without a newline waits for the next)
                    for log in logs:
                        log.write(line)
                        log.flush()
                    if echo is not None and is_progress_line(text := line.decode(errors="replace")):
                        print(f"{echo}: {text.rstrip()}", flush=True)
            rc = proc.wait()
        except BaseException:  # as subprocess.call does: never leave the worker behind
            proc.kill()
            proc.wait()
            raise
        finally:
            procs.forget(proc)
        if procs.stopping and rc != 0:
            for log in logs:
                log.write(f"\n===== {time.strftime('%Y-%m-%dT%H:%M:%S')} stopped by the sweep (exit {rc}); "
                          f"re-running the sweep resumes from the last checkpoint\n".encode())
        return rc
    finally:
        for log in logs:
            log.close()


def _ray_task(cmd: list[str], log_paths: list[str], threads: int) -> int:
    return _launch(cmd, log_paths, threads)


@dataclass
class Tracker:
    """Counts runs and prints the sweep-level summary line as runs finish."""

    total: int
    workers: int
    done: int = 0
    failed: list[tuple[str, int, Path]] = field(default_factory=list)
    interrupted: list[tuple[str, int]] = field(default_factory=list)  # runs whose worker a stop ended
    running: int = 0
    durations: list[float] = field(default_factory=list)
    t0: float = field(default_factory=time.perf_counter)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def finish(self, method: str, seeds: Sequence[int], rc: int, seconds: float, logs: Sequence[Path]) -> None:
        """A task (one process: one run, or a population of runs) ended with exit code ``rc``."""
        with self.lock:
            self.running -= len(seeds)
            self.durations.extend([seconds] * len(seeds))
            for seed, log in zip(seeds, logs):
                if rc == 0:
                    self.done += 1
                    status = "done"
                else:
                    self.failed.append((method, seed, log))
                    status = f"FAILED (exit {rc}; log {log})"
                print(f"{method}/seed{seed}: {status} in {fmt_time(seconds)} | {self.line()}", flush=True)

    def start(self, runs: int = 1) -> None:
        with self.lock:
            self.running += runs

    def interrupt(self, method: str, seeds: Sequence[int]) -> None:
        """A task's worker was ended by a stop of the sweep (its runs resume on a re-run)."""
        with self.lock:
            self.running -= len(seeds)
            self.interrupted.extend((method, int(s)) for s in seeds)

    def line(self) -> str:
        finished = self.done + len(self.failed)
        pending = self.total - finished - self.running
        eta = "?"
        if self.durations:
            mean = sum(self.durations) / len(self.durations)
            eta = fmt_time(mean * (pending + 0.5 * self.running) / max(1, self.workers))
        return (f"{finished}/{self.total} finished: done {self.done}, failed {len(self.failed)}, "
                f"running {self.running}, pending {pending}, elapsed {fmt_time(time.perf_counter() - self.t0)}, "
                f"ETA {eta}")


class SweepStopped(KeyboardInterrupt):
    """The sweep was stopped by signal ``signum`` (SIGINT or SIGTERM) and ended its workers;
    ``interrupted``: the runs whose workers were ended, ``not_started``: the number never started.
    ``exit_code``: 128 + signum (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signum: int, interrupted: Sequence[tuple[str, int]] = (), not_started: int = 0):
        super().__init__(signum)
        self.signum, self.interrupted, self.not_started = int(signum), list(interrupted), int(not_started)
        self.exit_code = 128 + self.signum

    def __str__(self) -> str:
        name = signal.Signals(self.signum).name
        runs = ", ".join(f"{m}/seed{s}" for m, s in self.interrupted) or "none"
        later = f" ({self.not_started} more not started)" if self.not_started else ""
        return (f"hpamoec sweep: stopped by {name}; interrupted runs: {runs}{later}; re-run the same command to "
                f"resume them from their last checkpoints")


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise :class:`SweepStopped` in the main thread, once (later
    ones are ignored while the sweep stops its workers); the previous handlers come back on exit.
    Outside the main thread (where signal.signal raises) nothing is installed; a signal whose
    handler is SIG_IGN stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: list[int] = []

    def handler(signum: int, frame: Any) -> None:
        if not fired:
            fired.append(signum)
            raise SweepStopped(signum)

    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        old = signal.getsignal(signum)
        if old is not signal.SIG_IGN:
            previous[signum] = old
            signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old if old is not None else signal.SIG_DFL)


def execute(runs_dir: Path, todo: list[tuple[str, int]], backend: str = "local", workers: int | None = None,
            ray_address: str | None = None, threads: int = 0, populations: bool = True) -> Tracker:
    """Run ``todo`` (method, seed) pairs, the seeds of each HPA-MoEC-family method as one
    population task unless ``populations`` is False; returns the tracker (failed runs listed).
    ``workers`` bounds the processes running at once (a population task is one).

    Local backend: SIGTERM or SIGINT (Ctrl-C) to this process, called from the main thread, stops
    the sweep: no worker starts any more, the live ones are terminated (SIGTERM, SIGKILL after
    STOP_GRACE_S) and reaped, then :class:`SweepStopped` names the interrupted runs (a re-run
    resumes them from their last checkpoints; docs/experiments.md, "Resumability")."""
    workers = max(1, int(workers or os.cpu_count() or 1))
    tracker = Tracker(total=len(todo), workers=workers)
    if not todo:
        return tracker
    tasks = tasks_of(todo, populations)
    print(f"sweep {runs_dir}: {len(todo)} runs on {backend} in {len(tasks)} processes ({workers} workers) | "
          f"{tracker.line()}", flush=True)
    from hpamoec.utils.runlog import mark_run_dir

    for m, s in todo:  # the run folders are ours before their train.log is opened (utils/runlog.py)
        mark_run_dir(run_dir_of(runs_dir, m, s))

    def logs_of(method: str, seeds: Sequence[int]) -> list[Path]:
        return [run_dir_of(runs_dir, method, s) / LOG_FILE for s in seeds]

    if backend == "local":
        procs = WorkerProcesses()

        def job(method: str, seeds: tuple[int, ...]) -> None:
            if procs.stopping:
                return
            logs = logs_of(method, seeds)
            tracker.start(len(seeds))
            t0 = time.perf_counter()
            try:
                rc = _launch(worker_command(runs_dir, method, seeds), [str(p) for p in logs], threads, procs,
                             echo=f"{method}/{','.join(f'seed{s}' for s in seeds)}")
            except WorkersStopped:
                tracker.start(-len(seeds))
                return
            if procs.stopping and rc != 0:
                tracker.interrupt(method, seeds)
            else:
                tracker.finish(method, seeds, rc, time.perf_counter() - t0, logs)

        with _stop_on_signals():
            pool = futures.ThreadPoolExecutor(max_workers=workers)
            try:
                fs = [pool.submit(job, m, s) for m, s in tasks]
                futures.wait(fs)  # every task runs, even after one raised
                pool.shutdown(wait=True)
                for f in fs:
                    f.result()  # a job's own error (not a worker's failure: that is in the tracker)
            except KeyboardInterrupt as exc:
                procs.stop(STOP_GRACE_S)
                pool.shutdown(wait=True, cancel_futures=True)
                signum = exc.signum if isinstance(exc, SweepStopped) else int(signal.SIGINT)
                with tracker.lock:
                    left = tracker.total - tracker.done - len(tracker.failed) - len(tracker.interrupted)
                raise SweepStopped(signum, tracker.interrupted, left) from None
        return tracker
    if backend == "ray":
        ray = _import_ray()
        started_here = not ray.is_initialized()
        if started_here:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if ray_address:
                kw["address"] = ray_address
            else:
                kw["num_cpus"] = workers
            ray.init(**kw)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
            refs = {}
            for m, seeds in tasks:
                logs = logs_of(m, seeds)
                refs[task.remote(worker_command(runs_dir, m, seeds), [str(p) for p in logs], threads)] = (
                    m, seeds, logs, time.perf_counter())
                tracker.start(len(seeds))
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                m, seeds, logs, t0 = refs[ready[0]]
                try:
                    rc = int(ray.get(ready[0]))
                except Exception as exc:  # the task itself died (node lost, ...)
                    for log in logs:
                        with open(log, "a") as fh:
                            fh.write(f"\nRay task failed: {exc}\n")
                    rc = -1
                tracker.finish(m, seeds, rc, time.perf_counter() - t0, logs)
        finally:
            if started_here:
                ray.shutdown()
        return tracker
    raise ValueError(f"unknown backend {backend!r}; expected 'local' or 'ray'")


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError(f"--backend ray needs Ray: {install_hint('ray')} (or pip install ray)") from None
    return ray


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
    preset: str = doc("Agent preset of every method: paper or cpu.", "cpu")
    num_envs: int = doc("Roads per training run, B.", 16)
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
    checkpoint_every: int | None = doc("Transitions between checkpoints (None: the preset's).", None)
    eval_at: tuple[int, ...] | None = doc(
        "Training budgets (transitions) at which each learning run's step checkpoint is evaluated on sim, besides "
        "the final evaluation; () none; None: the sweep folder's (sweep.json), none for a new sweep.", None)
    eval_at_episodes: int | None = doc(
        "Test episodes per eval_at evaluation: the first of the final evaluation's (seeds eval_seed + k); "
        "None: the sweep folder's, else 100.", None)
    device: str = doc("Torch device for training.", "auto")
    recipe: str = doc("Training recipe of every learning method: 'paper' or 'authors' (docs/paper-notes.md, "
                      "'Training recipes').", "paper")
    eval_every: int = doc("Transitions between validations of every learning run (0: none; docs/experiments.md).",
                          10_000)
    val_episodes: int = doc("Validation episodes per validation (seeds 2,000,000 + k).", 20)
    torch_threads: int | None = doc(
        "Torch/OpenMP threads per worker process (None: 1, as `hpamoec train`; 0: torch's default). One "
        "thread per worker, because two sweeps at 2 threads each on 2 cores trained 7x slower "
        "(docs/performance.md); give more only when the cores are the sweep's alone.", None)
    engine: str = doc("Traffic engine for training and the sim scenario: 'ours' or 'highway-env'.", "ours")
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
        _highd_replay({"highd_speed_scale": cfg.highd_speed_scale}, "--highd-speed-scale")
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
        sys.exit(worker_main(sys.argv[2:]))
    from hpamoec.cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))

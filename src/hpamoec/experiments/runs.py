"""The run folders of a sweep and what state they are in; the settings-folder protocol sweep and
front share.

Layout of a sweep folder (docs/experiments.md; ``hpamoec report``, ``status``, ``export``,
``compare`` and ``diagnose`` read it through this module)::

    RUNS_DIR/
      sweep.json                       the sweep's settings (methods, seeds, steps, preset, env config, ...)
      <method>/seed<S>/                a run folder of ``hpamoec.experiments.train.train(..., out=this)``
      <method>/seed<S>/done.json       written atomically once training reached the sweep's step count
      <method>/seed<S>/eval/<scenario>.csv / .json   per-episode metrics / summary of the final checkpoint
      <method>/seed<S>/eval/steps/sim_<M>.csv / .json  the same for the step checkpoint of --eval-at milestone M
      <method>/seed<S>/train.log       stdout and stderr of the run's worker process (a progress line
                                       every 30 s, echoed by the sweep)

A run is *trained* when its done.json records the sweep's step count, *finished* when it is also
tested on every scenario (and every --eval-at milestone) the sweep asks for (:func:`is_finished`).
The rule-based driver (``rule``) has no training and is deterministic: it has one run,
``rule/seed0``, with eval files only.

sweep.json and front.json hold one training run's settings under the names of
:class:`~hpamoec.experiments.run_settings.RunSettings`' fields (:func:`run_settings_of` reads
them back), besides each folder's own (methods, seeds, scenarios or omegas, ...).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.run_settings import RunSettings
from hpamoec.experiments.scenarios import SCENARIO_NAMES, SCENARIOS as SCENARIOS_BY_NAME
from hpamoec.utils.runlog import settings_diff

SWEEP_FILE = "sweep.json"
DONE_FILE = "done.json"
LOG_FILE = "train.log"
SCENARIOS = SCENARIO_NAMES  # the registered test scenarios (experiments/scenarios.py)

RULE_SEEDS = (0,)  # the rule driver is deterministic: one run on the shared test episodes
EVAL_AT_EPISODES = 100  # test episodes per --eval-at evaluation unless given
HIGHD_SPEED_SCALE = 1.0  # the highd scenario's replay speed unless given: real speed (docs/highd.md)
STEP_EVAL_DIR = Path("eval") / "steps"  # RUN/eval/steps/sim_{m:08d}.csv / .json: --eval-at milestone m

# settings that define the runs' contents: a re-run into the same folder must agree on them
# (a front adds its agent overrides, one set for every method; a sweep compares each method's own)
IDENTITY_KEYS = ("preset", "recipe", "eval_every", "val_episodes", "steps", "num_envs", "episodes", "eval_seed",
                 "env_overrides", "checkpoint_every", "engine")
# what two sweep folders must share for `hpamoec report` to merge them: the identity keys, the
# evaluation-only settings that decide which test episodes a run's numbers come from, and each
# method's --set overrides (compared for the methods both folders plan: :func:`comparable_diff`)
COMPARABLE_KEYS = (*IDENTITY_KEYS, "eval_at", "eval_at_episodes", "highd_speed_scale", "overrides")
# what decides which test episodes a run's final numbers come from: sweeps compared seed by seed
# (`hpamoec compare`, paired differences) must share them (the highd recordings' folder too, which
# compare cannot check: its path is spelled as each sweep was given it)
PAIRED_KEYS = ("episodes", "eval_seed", "env_overrides", "engine", "highd_speed_scale")
# what a sweep.json or front.json written before --recipe and validation existed ran with
OLD_DEFAULTS = {"recipe": "paper", "eval_every": 0, "val_episodes": 20}


def setting_of(settings: Mapping[str, Any], key: str) -> Any:
    """One sweep setting by its :func:`comparable_diff` key (an old sweep.json counts with
    :data:`OLD_DEFAULTS`); ``overrides.<method>``: that method's ``--set`` overrides (``{}``
    without any), None when the sweep does not plan the method."""
    full = {**OLD_DEFAULTS, **settings}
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
# the settings-folder protocol (sweep.json, front.json)
# ---------------------------------------------------------------------------------------------
def read_settings(folder: str | Path, name: str, command: str, required: Sequence[str]) -> dict[str, Any]:
    """``folder/name``, the settings file of a folder of runs made by ``hpamoec command``:
    FileNotFoundError without one, a one-line ValueError naming it when damaged or lacking one of
    ``required`` (utils/runlog.py, ``read_run_config``)."""
    from hpamoec.utils.runlog import read_run_config

    path = Path(folder) / name
    if not path.exists():
        raise FileNotFoundError(f"{folder} has no {name} (not a {command} folder made by `hpamoec {command}`)")
    return read_run_config(path, required=tuple(required))


def merged_plan(old: Mapping[str, Any], new: Mapping[str, Any]) -> dict[str, Any]:
    """``new`` settings over a folder's ``old`` ones: the methods (in METHODS order) and seeds of
    both, so that a re-run extends a folder, and the folder's ``created``."""
    merged = dict(new)
    merged["methods"] = [m for m in METHODS if m in set(old.get("methods", [])) | set(new["methods"])]
    merged["seeds"] = sorted(set(old.get("seeds", [])) | set(new["seeds"]))
    merged["created"] = old.get("created", new["created"])
    return merged


def run_settings_of(settings: Mapping[str, Any], method: str, overrides: Mapping[str, Any],
                    seed: int = 0) -> RunSettings:
    """The settings a folder's sweep.json or front.json gives a fresh run of ``method`` and
    ``seed``, with ``overrides`` (its agent overrides; a sweep keeps them per method). An old
    file counts with :data:`OLD_DEFAULTS`."""
    s = {**OLD_DEFAULTS, **settings}
    return RunSettings(method, preset=s["preset"], recipe=s["recipe"], steps=int(s["steps"]),
                       num_envs=int(s["num_envs"]), seed=int(seed), overrides=overrides, env_overrides=s.get("env_overrides") or {},
                       checkpoint_every=s.get("checkpoint_every"), eval_every=int(s["eval_every"]),
                       val_episodes=int(s["val_episodes"]), device=s.get("device", "auto"),
                       engine=s.get("engine", "ours"), torch_threads=s.get("torch_threads"))


def write_done(run_dir: Path, n: int, steps: int, how: str, t0: float, members: int = 1) -> None:
    """done.json once training reached ``steps`` (``n`` transitions, ``how``: trained or resumed,
    ``t0``: its perf_counter start); ``members``: the population's size (its members share the
    wall time ``seconds``)."""
    from hpamoec.utils.io import atomic_write_json

    if n < steps:
        raise RuntimeError(f"training stopped at {n} of {steps} transitions")
    atomic_write_json(run_dir / DONE_FILE, {"num_timesteps": n, "steps": steps, "how": how,
                                           "seconds": time.perf_counter() - t0, "members": int(members),
                                           "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})


# ---------------------------------------------------------------------------------------------
# a sweep's settings and its runs
# ---------------------------------------------------------------------------------------------
def load_settings(runs_dir: str | Path) -> dict[str, Any]:
    """A sweep folder's sweep.json (checked: :func:`check_settings_types`)."""
    settings = read_settings(runs_dir, SWEEP_FILE, "sweep", ("methods", "seeds", "steps", "scenarios"))
    check_settings_types(settings, Path(runs_dir) / SWEEP_FILE)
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
    return HIGHD_SPEED_SCALE if value is None else value  # checked by ReplayConfig (highd_replay)


def highd_replay(settings: Mapping[str, Any], flag: str) -> Any:
    """The highd scenario's ``ReplayConfig`` at the sweep's ``highd_speed_scale``, built as
    ``hpamoec evaluate --speed-scale`` builds it (:func:`hpamoec.experiments.evaluate.replay_config`;
    a bad value: a one-line ValueError naming ``flag``)."""
    from hpamoec.experiments.evaluate import replay_config

    return replay_config(highd_speed_scale(settings), flag)


def summary_field(csv_path: Path, key: str, missing: Any = None) -> Any:
    """``key`` of the JSON summary beside an evaluation CSV (``missing`` when the JSON lacks it);
    None when the CSV or a readable JSON object is missing."""
    if not csv_path.exists():
        return None
    try:
        summary = json.loads(csv_path.with_suffix(".json").read_text())
    except (OSError, json.JSONDecodeError, ValueError):
        return None
    return summary.get(key, missing) if isinstance(summary, dict) else None


def milestone_current(csv_path: Path, episodes: int) -> bool:
    """The milestone's CSV exists and its JSON records ``episodes`` test episodes (another count,
    from an earlier --eval-at-episodes, is evaluated again)."""
    try:
        return int(summary_field(csv_path, "episodes")) == int(episodes)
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


def final_current(run_dir: Path, scenario: str, settings: Mapping[str, Any], which: str = "latest") -> bool:
    """The final evaluation's CSV and its JSON summary exist (evaluate writes the JSON after the
    CSV, so a test killed between the two is run again) and, for ``highd``, the JSON records the
    sweep's ``highd_speed_scale`` as ``speed_scale`` (another scale, from an earlier
    --highd-speed-scale, is evaluated again; a JSON without the key is from before the setting,
    when the sweep replayed at real speed, 1.0)."""
    path = final_csv(run_dir, scenario, which)
    if not SCENARIOS_BY_NAME[scenario].recorded:
        return summary_field(path, "episodes", missing=0) is not None
    try:
        return float(summary_field(path, "speed_scale", HIGHD_SPEED_SCALE)) == highd_speed_scale(settings)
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
                    if not milestone_current(milestone_csv(run_dir, m), n)]
    missing += [sc if which == "latest" else f"{sc}_{which}" for sc in settings["scenarios"]
                for which in tested_checkpoints(settings, method) if not final_current(run_dir, sc, settings, which)]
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

"""``hpamoec train``: train one method (HPA-MoEC, an ablation, a baseline, or the rule driver).

One run's settings are a :class:`~hpamoec.experiments.run_settings.RunSettings` (``train(settings,
out=...)``; the keyword form ``train(method, preset=..., ...)`` builds one). Builds the method's env
(agents/methods.py: action mode, reward) over B roads, its agent
(``method_spec(method).build``, agents/methods.py) from a preset plus ``--set`` overrides, writes the resolved config to
``RUN_DIR/config.json`` and trains with checkpoints; ``--resume`` continues a run folder from
its ``checkpoints/latest.pt``. config.json keys written here:

- ``method``, ``label``, ``family``, ``preset``: what was trained;
- ``agent``: the agent's resolved config (every field);
- ``env_config``: the resolved env config (what ``HighwayVectorEnv(B, env_config)`` takes);
- ``train``: ``steps``, ``num_envs``, ``seed``, ``device``, ``checkpoint_every``;
- ``overrides``: the ``--set`` / ``--env-set`` values as given.

The agents add their own view (``env``: spaces and road count; ``sb3``: versions).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from hpamoec.agents.methods import METHODS, env_config_for, method_spec, override_note
from hpamoec.agents.resources import MAX_ROADS, MAX_STEPS, check_fits, estimate_memory
from hpamoec.experiments.cli_args import ARGUMENTS, add_shared, refuse_flag_keys
from hpamoec.experiments.run_settings import RunSettings
from hpamoec.utils.config import (merge_env_overrides, parse_env_overrides, parse_overrides, require_at_least,
                                  to_dict)

__all__ = ["RunSettings", "train", "resume", "train_population", "resume_population", "resolved_env_config",
           "parse_env_overrides", "merge_env_overrides", "TrainingInterrupted"]


class TrainingInterrupted(Exception):
    """Ctrl-C during training: the step reached, the run folder and the last checkpoint's step.

    A population (:func:`train_population`) raises one for all its members: ``run_dir`` and
    ``checkpoint_step`` are member 0's, ``members`` lists ``(run_dir, checkpoint_step)`` of each.
    """

    def __init__(self, step: int, run_dir: Path, checkpoint_step: int | None,
                 members: Sequence[tuple[Path, int | None]] = ()):
        self.step, self.run_dir, self.checkpoint_step = int(step), Path(run_dir), checkpoint_step
        self.members = [(Path(d), c) for d, c in members] or [(self.run_dir, checkpoint_step)]
        if len(self.members) == 1:
            super().__init__(f"interrupted at step {step}; {_what_next(self.run_dir, checkpoint_step)}")
        else:
            super().__init__(f"interrupted at step {step} (a population of {len(self.members)} runs); "
                             + "; ".join(_what_next(d, c) for d, c in self.members))


def _what_next(run_dir: Path, checkpoint_step: int | None) -> str:
    saved = (f"the last checkpoint (step {checkpoint_step}) is intact" if checkpoint_step is not None
             else "no checkpoint was written yet")
    resume = (f"resume with hpamoec train --resume --out {run_dir}" if checkpoint_step is not None
              else f"start again with {_start_again(run_dir)}")
    return f"{resume} ({saved})"


def _start_again(run_dir: Path) -> str:
    """The train command that starts ``run_dir``'s run over (from its config.json), as one line."""
    import shlex

    from hpamoec.utils.io import read_json

    cfg = read_json(Path(run_dir) / "config.json", {}) or {}
    t, over = cfg.get("train") or {}, cfg.get("overrides") or {}
    argv = ["hpamoec", "train", "--algo", str(cfg.get("method", "METHOD"))]
    for flag, value in (("--preset", cfg.get("preset")), ("--steps", t.get("steps")), ("--num-envs", t.get("num_envs")),
                        ("--seed", t.get("seed")), ("--checkpoint-every", t.get("checkpoint_every")),
                        ("--device", t.get("device")), ("--engine", t.get("engine")), ("--recipe", t.get("recipe")),
                        ("--eval-every", t.get("eval_every")), ("--val-episodes", t.get("val_episodes"))):
        if value is not None:
            argv += [flag, str(value)]
    argv += [a for k, v in (over.get("set") or {}).items() for a in ("--set", f"{k}={v}")]
    argv += [a for k, v in _dotted(over.get("env_set") or {}) for a in ("--env-set", f"{k}={json.dumps(v)}")]
    return shlex.join([*argv, "--overwrite", "--out", str(run_dir)])


def _dotted(tree: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"action": {"acc_max": 2}}`` -> ``[("action.acc_max", 2)]`` (the --env-set spelling)."""
    out = []
    for k, v in tree.items():
        out += _dotted(v, f"{prefix}{k}.") if isinstance(v, Mapping) else [(f"{prefix}{k}", v)]
    return out


def resolved_env_config(method: str, env_config: Mapping[str, Any] | None) -> dict[str, Any]:
    """The env config with every default filled in and validated (JSON-friendly)."""
    from hpamoec.envs.config import resolve_config

    return _jsonable(resolve_config(env_config_for(method, env_config)))


def _jsonable(env_config: Mapping[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(dict(env_config), default=list))


# ---------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------
def _config_dict(method: str, preset: str, agent_cfg: Any, env_cfg: dict, train: dict, overrides: dict) -> dict:
    spec = method_spec(method)
    return {"method": method, "label": spec.label, "family": spec.family, "preset": preset,
            "agent": to_dict(agent_cfg), "env_config": env_cfg, "train": train, "overrides": overrides}


def _merge_config(run_dir: Path, ours: Mapping[str, Any]) -> None:
    """config.json = what the agent wrote, updated with the train command's resolved config
    (the agent's ``env`` view is kept)."""
    from hpamoec.utils.io import merge_json, read_json

    env_view = (read_json(run_dir / "config.json", {}) or {}).get("env", {})
    merge_json(run_dir / "config.json", {**ours, **({"env": env_view} if env_view else {})})


def check_validation_flags(eval_every: int, val_episodes: int) -> None:
    """The one-line refusals of --eval-every and --val-episodes (before anything is written)."""
    if not 0 <= eval_every <= MAX_STEPS:
        raise ValueError(f"--eval-every {eval_every}: expected transitions in [0, {MAX_STEPS}] (0 = no validation)")
    if not 1 <= val_episodes <= 10_000:
        raise ValueError(f"--val-episodes {val_episodes}: expected an integer in [1, 10000]")


def _prepare(run: RunSettings, out: str | Path | None) -> tuple[Any, Any, dict, Path, int, dict]:
    """One new run's spec, agent config, env config, run folder, step count and the train
    command's config view (checked; nothing is written yet)."""
    from hpamoec.envs import ENGINES
    from hpamoec.utils.device import check_device

    spec = method_spec(run.method)
    if run.engine not in ENGINES:
        raise ValueError(f"--engine must be one of {ENGINES}, got {run.engine!r}")
    require_at_least("--num-envs", run.num_envs, maximum=MAX_ROADS)
    if run.seed < 0:
        raise ValueError(f"--seed {run.seed}: expected an integer >= 0")
    check_device(run.device)
    refuse_flag_keys(run.overrides or {})
    run_dir = Path(out) if out is not None else Path("runs") / f"{run.method}-seed{run.seed}"
    over = dict(run.overrides or {})
    fields = {f.name for f in dataclasses.fields(spec.config_class)}
    over.setdefault("seed", run.seed)
    if "device" in fields:
        over.setdefault("device", run.device)
    if run.checkpoint_every is not None and "checkpoint_every" in fields:
        over["checkpoint_every"] = run.checkpoint_every
    if run.steps is not None and "total_timesteps" in fields:
        over["total_timesteps"] = run.steps
    agent_cfg, env_cfg = spec.resolve(run.preset, over, run.env_overrides, run.recipe)
    env_cfg = _jsonable(env_cfg)
    check_fits([estimate_memory(agent_cfg, env_cfg, run.num_envs)], f"run {run_dir}")
    total = int(getattr(agent_cfg, "total_timesteps", run.steps or 0))
    train_info = {"steps": total, "num_envs": int(run.num_envs), "seed": int(run.seed), "device": run.device,
                  "engine": run.engine, "recipe": run.recipe, "eval_every": int(run.eval_every) if spec.learns else 0,
                  "val_episodes": int(run.val_episodes),
                  "checkpoint_every": int(getattr(agent_cfg, "checkpoint_every", 0))}
    ours = _config_dict(run.method, run.preset, agent_cfg, env_cfg, train_info,
                        {"set": {k: str(v) for k, v in dict(run.overrides or {}).items()},
                         "env_set": dict(run.env_overrides or {})})
    return spec, agent_cfg, env_cfg, run_dir, total, ours


def _settings_of(run: RunSettings | str, given: Mapping[str, Any]) -> RunSettings:
    """``train``'s two forms: a RunSettings, or a method name and RunSettings' fields as keywords."""
    if isinstance(run, RunSettings):
        if given:
            raise TypeError(f"train with a RunSettings takes no settings keywords (got {', '.join(given)}); "
                            f"use dataclasses.replace(settings, ...)")
        return run
    return RunSettings(run, **given)


def _set_threads(run: RunSettings) -> None:
    """The run's ``torch_threads`` (None: the process's stays)."""
    if run.torch_threads is not None:
        from hpamoec.utils.device import set_torch_threads

        set_torch_threads(run.torch_threads, "torch_threads")


def _start(run_dir: Path, ours: Mapping[str, Any]) -> Any:
    """In a claimed run folder: write config.json and make the run's env."""
    from hpamoec.envs import make_vector_env

    _merge_config(run_dir, ours)
    t = ours["train"]
    return make_vector_env(t["num_envs"], config=ours["env_config"], seed=t["seed"], engine=t["engine"])


def train(run: RunSettings | str, *, out: str | Path | None = None, progress: bool = False, callback=None,
          overwrite: bool = False, **settings: Any) -> tuple[Any, Path]:
    """Train a new run of ``run`` (a :class:`RunSettings`, or a method name with RunSettings' fields
    as keywords: ``train("hpa-moec", preset="cpu", steps=2000)``) into ``out`` (default
    runs/METHOD-seedSEED); returns ``(agent, run_dir)``.

    The run folder is claimed first (utils/runlog.py: marker, lock): a folder that already holds a
    run or stale logs is refused unless ``overwrite`` clears it; Ctrl-C raises
    :class:`TrainingInterrupted`.
    """
    from hpamoec.utils.runlog import claim_run_dir

    run = _settings_of(run, settings)
    spec, agent_cfg, env_cfg, run_dir, total, ours = _prepare(run, out)
    _set_threads(run)
    with claim_run_dir(run_dir, fresh=True, overwrite=overwrite):
        env = _start(run_dir, ours)
        note = override_note(run.method, agent_cfg, run.overrides or {})  # once under way: refusals stay one line
        if note:
            print(f"hpamoec train: {note}", file=sys.stderr, flush=True)
        agent = spec.build(env, agent_cfg, run_dir=run_dir)
        agent.env_config = env_cfg  # stored in its checkpoints (evaluation never falls back to defaults)
        _learn(agent, total, run_dir, ours, progress, callback)
    return agent, run_dir


def trains_as_population(method: str) -> bool:
    """Whether ``method``'s seeds can train as one population (the HPA-MoEC family)."""
    from hpamoec.agents.hpamoec import HPAMoEC

    return issubclass(method_spec(method).agent_class, HPAMoEC)


def _claim_all(stack: contextlib.ExitStack, run_dirs: Sequence[Path], fresh: bool = False,
               overwrite: bool = False) -> None:
    """Claim every member's run folder for the whole population run (utils/runlog.py); one folder
    given twice is refused (two members would write one folder)."""
    from hpamoec.utils.runlog import claim_run_dir

    seen: dict[Path, Path] = {}
    for d in run_dirs:
        key = Path(d).resolve()
        if key in seen:
            raise ValueError(f"run folder {d} is given for two population members; one run folder per seed")
        seen[key] = d
    for d in run_dirs:
        stack.enter_context(claim_run_dir(d, fresh=fresh, overwrite=overwrite))


def train_population(run: RunSettings | str, seeds: Sequence[int], outs: Sequence[str | Path], *,
                     progress: bool = False, callback=None, overwrite: bool = False,
                     member_env_overrides: Sequence[Mapping[str, Any]] | None = None,
                     **settings: Any) -> tuple[Any, list[Path]]:
    """:func:`train` of every seed at once, as one population (agents/population.py): each seed's
    run folder ``outs[i]`` is what ``train(replace(run, seed=seeds[i]), out=outs[i])`` writes
    (``run``: as in :func:`train`; its own ``seed`` is not read).

    ``member_env_overrides[i]`` (optional) is merged over ``env_overrides`` for member i alone, e.g.
    ``{"reward": {"weights": [w, 1 - w]}}`` for members that differ in omega (``hpamoec front``);
    a seed may then appear more than once (one folder per member still).

    Every member's folder is claimed (as :func:`train` claims one) before any is written, and held
    until the population stops; ``overwrite`` as in :func:`train`, for each. Ctrl-C raises one
    :class:`TrainingInterrupted` naming every member's folder."""
    from hpamoec.agents.population import HPAMoECPopulation

    run = _settings_of(run, settings)
    if not trains_as_population(run.method):
        raise ValueError(f"method {run.method!r} does not train as a population (only the HPA-MoEC family does)")
    if len(seeds) != len(outs):
        raise ValueError(f"one run folder per seed: {len(seeds)} seeds, {len(outs)} folders")
    each = list(member_env_overrides) if member_env_overrides is not None else [{}] * len(seeds)
    if len(each) != len(seeds):
        raise ValueError(f"one member env override per seed: {len(seeds)} seeds, {len(each)} overrides")
    members = [dataclasses.replace(run, seed=int(s), env_overrides=merge_env_overrides(run.env_overrides or {}, e))
               for s, e in zip(seeds, each)]
    prepared = [_prepare(m, o) for m, o in zip(members, outs)]
    dirs = [p[3] for p in prepared]
    check_fits([estimate_memory(p[1], p[2], run.num_envs) for p in prepared], f"the population of {len(dirs)} runs")
    _set_threads(run)
    with contextlib.ExitStack() as stack:
        _claim_all(stack, dirs, fresh=True, overwrite=overwrite)
        envs = [_start(p[3], p[5]) for p in prepared]
        pop = HPAMoECPopulation.build(envs, [p[1] for p in prepared], dirs)
        for m, p in zip(pop.members, prepared):
            m.env_config = p[2]  # stored in its checkpoints (evaluation never falls back to defaults)
        _learn_population(pop, prepared[0][4], [(p[3], p[5]) for p in prepared], progress, callback)
    return pop, dirs


def resume_population(run_dirs: Sequence[str | Path], *, steps: int | None = None, device: str | None = None,
                      progress: bool = False, callback=None) -> tuple[Any, list[Path]]:
    """:func:`resume` of run folders of one method at the same step, as one population (every
    folder claimed until the population stops)."""
    from hpamoec.agents.population import HPAMoECPopulation, PopulationMember

    if steps is not None:
        require_at_least("--steps", steps, maximum=MAX_STEPS)
    dirs = [Path(d) for d in run_dirs]
    saved = [_saved_run(d) for d in dirs]
    with contextlib.ExitStack() as stack:
        _claim_all(stack, dirs)
        members = []
        for d, (ours, ckpt) in zip(dirs, saved):
            member = PopulationMember.load(ckpt, env=None, device=device, run_dir=d)
            _refuse_fewer_steps(steps, member, d)
            if member.env is None:  # no usable env snapshot: a fresh env, seeded by the agent
                why = member.env_snapshot_note
                member = PopulationMember.load(ckpt, env=_fresh_env(ours), device=device, run_dir=d)
                _say_no_snapshot(ckpt, why, member.num_timesteps)
            _check_settings(d, ours, member, ckpt, True)
            member.env_config = ours["env_config"]
            members.append(member)
        total = int(steps if steps is not None else saved[0][0]["train"]["steps"])
        views = []
        for d, (ours, _) in zip(dirs, saved):
            ours["train"]["steps"] = total
            views.append((d, {k: ours[k] for k in ours if k != "env"}))
        pop = HPAMoECPopulation(members)
        _learn_population(pop, total, views, progress, callback)
    return pop, dirs


def _refuse_fewer_steps(steps: int | None, agent: Any, run_dir: Path) -> None:
    """A resume continues a run: a --steps below what it has trained is refused (it would only
    have rewritten config.json's train.steps, the target of every later resume)."""
    done = int(agent.num_timesteps)
    if steps is not None and int(steps) < done:
        raise ValueError(f"--steps {steps} is below the {done} transitions {run_dir} has trained; a resume only "
                         f"continues a run (give a larger --steps, or none for its own)")


def _check_settings(run_dir: Path, ours: Mapping[str, Any], agent: Any, ckpt: Path, learns: bool) -> None:
    """config.json's agent and train settings against the checkpoint's (utils/runlog.py,
    ``check_run_settings``); a learning agent's run loop holds what its checkpoint recorded."""
    from hpamoec.utils.runlog import check_run_settings

    record = agent.loop.resume_record if learns else None
    check_run_settings(run_dir, ours, dataclasses.asdict(agent.config), record, ckpt)


def _say_no_snapshot(ckpt: Path, why: str | None, num_timesteps: int) -> None:
    """The note that a resume continues on a fresh env (its checkpoint holds no usable env snapshot)."""
    print(f"hpamoec train: note: {ckpt} holds no usable env snapshot ({why}); the run continues "
          f"from a fresh reset of its env seeded with seed + {num_timesteps}, so it is not bit-identical "
          f"to an uninterrupted run", file=sys.stderr, flush=True)


def _fresh_env(ours: Mapping[str, Any]) -> Any:
    """A new env of a run's config.json (for a checkpoint without an env snapshot)."""
    from hpamoec.envs import make_vector_env

    t = ours["train"]
    return make_vector_env(t["num_envs"], config=ours["env_config"], seed=t["seed"], engine=t.get("engine", "ours"))


def _saved_run(run_dir: Path) -> tuple[dict, Path]:
    """A resumable run folder's config.json (as written by train, checked; train.steps, num_envs
    and seed made ints) and its latest checkpoint; one-line errors naming the file."""
    from hpamoec.utils.runlog import check_resumable, read_run_config

    cfg_path, ckpt = run_dir / "config.json", run_dir / "checkpoints" / "latest.pt"
    if not run_dir.is_dir():
        raise FileNotFoundError(f"--out {run_dir} is not a resumable run folder (no such folder)")
    if not ckpt.exists():
        raise FileNotFoundError(f"{run_dir} is not a resumable run folder (no checkpoints/latest.pt)")
    ours = read_run_config(cfg_path, required=("method", "train.steps", "train.num_envs", "train.seed", "env_config"))
    method = ours.get("method")
    if not isinstance(method, str):
        raise ValueError(f"{cfg_path}: key 'method' = {method!r} is not a method name")
    method_spec(method)
    try:
        for key in ("steps", "num_envs", "seed"):
            ours["train"][key] = int(ours["train"][key])
    except (TypeError, ValueError):
        raise ValueError(f"{cfg_path}: train.steps, train.num_envs and train.seed must be integers") from None
    check_resumable(run_dir, ours)
    return ours, ckpt


def resume(run_dir: str | Path, *, steps: int | None = None, device: str | None = None, progress: bool = False,
           callback=None) -> tuple[Any, Path]:
    """Continue the run in ``run_dir`` from its latest checkpoint up to its (or the new) step count."""
    from hpamoec.utils.runlog import claim_run_dir

    run_dir = Path(run_dir)
    ours, ckpt = _saved_run(run_dir)
    spec = method_spec(ours["method"])
    if steps is not None:
        require_at_least("--steps", steps, maximum=MAX_STEPS)
    total = int(steps if steps is not None else ours["train"]["steps"])
    with claim_run_dir(run_dir):
        agent = spec.load(ckpt, env=None, device=device, run_dir=run_dir)
        _check_settings(run_dir, ours, agent, ckpt, spec.learns)
        _refuse_fewer_steps(steps, agent, run_dir)
        if agent.env is None and spec.learns:
            # no usable env snapshot in the checkpoint: continue on a fresh env (seeded by the agent)
            why = agent.env_snapshot_note
            agent = spec.load(ckpt, env=_fresh_env(ours), device=device, run_dir=run_dir)
            _say_no_snapshot(ckpt, why, agent.num_timesteps)
        agent.env_config = ours["env_config"]
        if agent.SCHEDULES_FOLLOW_NEW_BUDGET and total > int(ours["train"]["steps"]):
            print(f"hpamoec train: note: {ours['method']} continues to {total:,} transitions; SB3 measures its "
                  f"schedules (the step size under --recipe authors, DQN's epsilon) against this new budget, not "
                  f"the run's {int(ours['train']['steps']):,} (the HPA family keeps its first budget's; "
                  f"docs/baselines.md)", file=sys.stderr, flush=True)
        ours["train"]["steps"] = total
        _learn(agent, total, run_dir, {k: ours[k] for k in ours if k != "env"}, progress, callback)
    return agent, run_dir


def _learn(agent: Any, total: int, run_dir: Path, ours: Mapping[str, Any], progress: bool, callback) -> None:
    # The agent merges its own keys into config.json at the start of learn (RunLogger.write_config);
    # ours go back on top at the end so the train command's view is the final word.
    from hpamoec.experiments.evaluate import attach_validation

    attach_validation(agent, ours["method"], ours, progress)
    try:
        agent.learn(total, callback=callback, progress_bar=progress)
    except KeyboardInterrupt:
        raise TrainingInterrupted(int(agent.num_timesteps), run_dir, _checkpoint_step(run_dir)) from None
    _merge_config(run_dir, ours)


def _learn_population(pop: Any, total: int, views: Sequence[tuple[Path, Mapping[str, Any]]], progress: bool,
                      callback) -> None:
    """:func:`_learn` of a population: ``views`` holds each member's (run folder, train view)."""
    from hpamoec.experiments.evaluate import attach_validation

    for member, (_, view) in zip(pop.members, views):
        attach_validation(member, view["method"], view, progress)
    try:
        pop.learn(total, callback=callback, progress_bar=progress)
    except KeyboardInterrupt:
        members = [(d, _checkpoint_step(d)) for d, _ in views]
        raise TrainingInterrupted(int(pop.num_timesteps), members[0][0], members[0][1], members) from None
    for run_dir, ours in views:
        _merge_config(run_dir, ours)


def _checkpoint_step(run_dir: Path) -> int | None:
    """The step of ``run_dir``'s checkpoints/latest.pt (None: none, or unreadable)."""
    from hpamoec.utils.runlog import latest_checkpoint_step

    try:
        return latest_checkpoint_step(run_dir)
    except (ValueError, OSError):
        return None


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    methods = ", ".join(f"{m} ({s.label})" for m, s in METHODS.items())
    p.epilog = (
        f"methods: {methods}\n\n"
        "examples:\n"
        "  hpamoec train --algo hpa-moec --preset paper --steps 200000 --out runs/hpa-moec-s0\n"
        "  hpamoec train --algo sac-h --preset cpu --steps 5000 --num-envs 8 --set learning_rate=3e-4\n"
        "  hpamoec train --algo dqn --env-set duration=60 --env-set action.acc_max=2\n"
        "  hpamoec train --resume --out runs/hpa-moec-s0          # continue from checkpoints/latest.pt\n\n"
        "agent config fields (--set KEY=VALUE): docs/agent.md (the HPA-MoEC family) and docs/baselines.md (the SB3\n"
        "baselines); an unknown key is refused with the list of the method's keys"
    )
    p.add_argument("--algo", choices=sorted(METHODS), default=None, metavar="METHOD",
                   help="method to train (required unless --resume): " + ", ".join(sorted(METHODS)))
    add_shared(p, ["--preset", "--recipe", "--steps", "--num-envs", "--seed", "--out", "--set", "--env-set",
                   "--checkpoint-every", "--eval-every", "--val-episodes"],
               {"--steps": {"help": ARGUMENTS["--steps"]["help"] + "; with --resume: a new, larger total"},
                "--out": {"help": "run folder (default: runs/METHOD-seedSEED)"}})
    p.add_argument("--resume", action="store_true",
                   help="continue the run folder --out from its checkpoints/latest.pt (method and configs from its "
                        "config.json)")
    p.add_argument("--overwrite", action="store_true",
                   help="start over in a run folder that holds a run or the logs of one that stopped before its "
                        "first checkpoint: clears config.json, the CSVs, tb/, checkpoints/ and eval/ first "
                        "(never in a folder hpamoec did not create)")
    add_shared(p, ["--progress", "--device", "--torch-threads", "--engine", "--debug"])


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except TrainingInterrupted as exc:
        print(f"hpamoec train: {exc}", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    from hpamoec.utils.device import check_device

    check_device(args.device)
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: expected an integer >= 0")
    if args.steps is not None:
        require_at_least("--steps", args.steps, maximum=MAX_STEPS)
    if args.checkpoint_every is not None and args.checkpoint_every < 0:
        raise ValueError(f"--checkpoint-every {args.checkpoint_every}: expected an integer >= 0 "
                         f"(0 = only at the end of training)")
    check_validation_flags(args.eval_every, args.val_episodes)
    progress = bool(args.progress)  # a bar on a terminal, plain lines into a file or pipe (utils/progress.py)
    if progress:
        from hpamoec.utils.progress import starting

        starting(f"train {args.algo}" if not args.resume else f"train --resume {args.out}")
    t0 = time.perf_counter()
    if args.resume:
        if args.out is None:
            raise ValueError("--resume needs --out RUN_DIR (the run folder to continue)")
        refused = [name for name, given in (("--set", args.set_), ("--env-set", args.env_set),
                                            ("--recipe", args.recipe != "paper"),
                                            ("--eval-every", args.eval_every != ARGUMENTS["--eval-every"]["default"]),
                                            ("--val-episodes",
                                             args.val_episodes != ARGUMENTS["--val-episodes"]["default"]),
                                            ("--checkpoint-every", args.checkpoint_every is not None),
                                            ("--engine", args.engine != "ours"),
                                            ("--overwrite", args.overwrite)) if given]
        if refused:
            raise ValueError(f"--resume continues a run with its saved configs; {', '.join(refused)} cannot change them")
        from hpamoec.utils.runlog import read_run_config

        cfg_path = Path(args.out) / "config.json"
        saved = read_run_config(cfg_path) if cfg_path.exists() else {}
        trained = saved.get("train", {})
        for flag, given, was in (("--seed", args.seed, trained.get("seed")),
                                 ("--num-envs", args.num_envs, trained.get("num_envs")),
                                 ("--preset", args.preset, saved.get("preset"))):
            if given != ARGUMENTS[flag]["default"] and was is not None and given != was:
                raise ValueError(f"{flag} {given} but {args.out} was trained with {was}; --resume continues a run "
                                 f"with its saved configs (leave {flag} out)")
        if args.algo is not None and saved.get("method") not in (None, args.algo):
            raise ValueError(f"--algo {args.algo!r} but {args.out} holds a {saved.get('method')!r} run")
        start = _checkpoint_step(Path(args.out))
        agent, run_dir = resume(args.out, steps=args.steps, device=None if args.device == "auto" else args.device,
                                progress=progress)
        if start is not None and int(agent.num_timesteps) <= start:
            print(f"run folder {run_dir} was already finished at {start} transitions; nothing to train "
                  f"(give a larger --steps to continue it)")
            return 0
    else:
        if args.algo is None:
            raise ValueError("--algo METHOD is required (or --resume --out RUN_DIR)")
        run = RunSettings(args.algo, preset=args.preset, recipe=args.recipe, steps=args.steps, num_envs=args.num_envs,
                          seed=args.seed, overrides=parse_overrides(args.set_),
                          env_overrides=parse_env_overrides(args.env_set), checkpoint_every=args.checkpoint_every,
                          eval_every=args.eval_every, val_episodes=args.val_episodes, device=args.device,
                          engine=args.engine)  # the threads: cli.py has set --torch-threads for every command
        agent, run_dir = train(run, out=args.out, progress=progress, overwrite=args.overwrite)
    n = int(agent.num_timesteps)
    print(f"trained {n} transitions in {time.perf_counter() - t0:.1f} s; run folder {run_dir}")
    print(f"evaluate with: hpamoec evaluate {run_dir}")
    return 0

"""A sweep's worker: trains (or resumes, or skips) and tests the runs of one task, in its own
process (``python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD SEED[,SEED...]``, started
by experiments/pool.py; its stdout is the runs' train.log).

One seed trains alone (:func:`run_one`), several as populations (:func:`run_group`,
agents/population.py); then every run's final checkpoint is tested on each scenario it lacks and,
with ``--eval-at``, its step checkpoints on ``sim`` (:func:`evaluate_milestones`). What a run
lacks is experiments/runs.py's (:func:`~hpamoec.experiments.runs.missing_tests`).
"""

from __future__ import annotations

import sys
import time
import traceback
from pathlib import Path
from typing import Any, Mapping, Sequence

from hpamoec.agents.methods import method_spec
from hpamoec.experiments.run_settings import RunSettings
from hpamoec.experiments.scenarios import SCENARIOS
from hpamoec.experiments.runs import (DONE_FILE, HIGHD_SPEED_SCALE, checkpoint_for_milestone, eval_at_episodes,
                                      final_csv, final_current, highd_replay, highd_speed_scale, is_trained,
                                      load_settings, milestone_csv, milestone_current, milestones_to_evaluate,
                                      run_dir_of, run_settings_of, summary_field, tested_checkpoints, trained_steps,
                                      write_done)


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


def _set_threads(settings: Mapping[str, Any]) -> None:
    """A worker runs torch at the sweep's ``torch_threads`` (the rule of every command, utils/device.py)."""
    from hpamoec.utils.device import set_torch_threads

    set_torch_threads(settings.get("torch_threads"), "sweep.json torch_threads")


def _run_settings(settings: Mapping[str, Any], method: str, seed: int = 0) -> RunSettings:
    """What a fresh run of ``method`` trains with; it starts clean (``overwrite``: the sweep owns its
    folders)."""
    return run_settings_of(settings, method, settings["overrides"].get(method, {}), seed)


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
                agent, _ = train(_run_settings(settings, method, seed), out=run_dir, progress=True, overwrite=True)
                did["trained"] = "trained"
            n = int(agent.num_timesteps)
            write_done(run_dir, n, steps, did["trained"], t0)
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
            pop, _ = train_population(_run_settings(settings, method), group, [dirs[s] for s in group],
                                      progress=True, overwrite=True)
            how = "trained"
        else:
            _say(f"{method}/{names}: resuming from checkpoints/latest.pt (step {at}) up to {steps} transitions "
                 f"as one population")
            pop, _ = resume_population([dirs[s] for s in group], steps=steps, device=settings.get("device"),
                                        progress=True)
            how = "resumed"
        for s in group:
            write_done(dirs[s], int(pop.num_timesteps), steps, how, t0, members=len(group))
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
        if milestone_current(out, episodes):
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
    was replayed at another speed scale than the sweep's ``highd_speed_scale``: :func:`final_current`)."""
    from hpamoec.experiments.evaluate import checkpoint_field, evaluate, format_summary

    spec = method_spec(method)
    run_dir = run_dir_of(runs_dir, method, seed)
    done = []
    for which in tested_checkpoints(settings, method):
        agent = None
        for scenario in settings["scenarios"]:
            out = final_csv(run_dir, scenario, which)
            name = out.name
            if final_current(run_dir, scenario, settings, which):
                _say(f"{method}/seed{seed}: eval/{name} exists, skipping")
                continue
            if out.exists():
                was = summary_field(out, "speed_scale", HIGHD_SPEED_SCALE)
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
            if SCENARIOS[scenario].recorded:
                highd = {"highd_dir": settings["highd_dir"], "replay": highd_replay(settings, "highd_speed_scale")}
                extra["speed_scale"] = highd["replay"].speed_scale
            res = evaluate(agent, method, env_cfg, episodes=int(settings["episodes"]), seed=int(settings["eval_seed"]),
                           num_envs=int(settings.get("eval_num_envs", 16)), scenario=scenario, progress=True, out=out,
                           extra=extra, highd=highd, engine=settings.get("engine", "ours"))
            label = f"{spec.label} ({which} checkpoint)" if which != "latest" else spec.label
            print(format_summary(res["summary"], f"{label} on {scenario} ({res['seconds']:.1f} s)"), flush=True)
            done.append(scenario if which == "latest" else f"{scenario}_{which}")
    return done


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

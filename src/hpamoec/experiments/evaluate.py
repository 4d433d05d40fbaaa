"""``hpamoec evaluate``: one evaluator for every method (paper §IV.D: 200 test episodes).

The policy acts deterministically on B roads of one :class:`~hpamoec.envs.HighwayVectorEnv`;
episode ``k`` always starts from seed ``seed + k`` (a road that finishes an episode is re-seeded
for the next unassigned one), so the per-episode results depend on the checkpoint and the seeds
only, not on B or on which road ran which episode. Outputs:

- a per-episode CSV (``method, seed, episode`` then every metric key of
  :data:`hpamoec.envs.metrics.METRIC_KEYS`), written atomically;
- a JSON summary beside it (same stem, ``.json``): :func:`hpamoec.envs.metrics.aggregate` plus the
  evaluation's settings;
- a printed summary: AR, AS, NL, VS, VA, CR per step %, CR per episode %.

``--scenario sim`` (default) is the simulated highway; ``--scenario highd --highd-dir DIR``
replays HighD-format recordings through ``hpamoec.data.replay.make_vector_env`` (the same MDP
with recorded traffic; episode k's ego is drawn from seed + k there too).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hpamoec.agents.methods import env_config_for, method_spec
from hpamoec.experiments.cli_args import ARGUMENTS, add_shared
from hpamoec.experiments.scenarios import SCENARIO_NAMES, scenario as test_scenario
from hpamoec.utils.config import require_at_least

SUMMARY_KEYS = (("AR", "AR", "{:.3f}"), ("AS", "AS [m/s]", "{:.2f}"), ("NL", "NL", "{:.2f}"),
                ("VS", "VS [rad^2]", "{:.4f}"), ("VA", "VA [m^2/s^4]", "{:.3f}"),
                ("CR_step", "CR per step [%]", "{:.3f}"), ("CR_episode", "CR per episode [%]", "{:.2f}"))
ID_COLUMNS = ("method", "seed", "episode")


# ---------------------------------------------------------------------------------------------
# the evaluation loop
# ---------------------------------------------------------------------------------------------
DEFAULT_EVAL_SEED = 1_000_000  # test episodes start far from the training seeds (0, 1, ... per road)


def make_eval_env(method: str, env_config: Mapping[str, Any] | None, num_envs: int, scenario: str = "sim",
                  highd: Mapping[str, Any] | None = None, engine: str = "ours"):
    """The vector env a method is evaluated on (its action mode, vector reward).

    ``scenario="highd"``: ``hpamoec.data.replay.make_vector_env(num_envs, config, **highd)`` with
    ``highd = {"highd_dir": ..., "recordings": ...}`` (recorded traffic; same MDP otherwise).
    """
    return test_scenario(scenario).make_env(num_envs, env_config_for(method, env_config), engine, highd)


def replay_config(speed_scale: float, flag: str):
    """The ``highd["replay"]`` of a highd evaluation replayed at slow-motion factor ``speed_scale``
    (``ReplayConfig.speed_scale``, docs/highd.md); a bad value is a one-line ValueError naming
    ``flag`` (``hpamoec evaluate --speed-scale``, ``hpamoec sweep --highd-speed-scale``)."""
    from hpamoec.data.replay import ReplayConfig

    try:
        return ReplayConfig(speed_scale=speed_scale)
    except ValueError as exc:
        raise ValueError(f"{flag} {speed_scale}: {exc}") from None


def _reset_roads(env: Any, roads: np.ndarray, seeds: list[int], obs: np.ndarray) -> np.ndarray:
    """Re-seed and reset ``roads`` of a vector env in place of its unseeded autoreset."""
    from hpamoec.envs.core import mdp_core

    fresh = mdp_core(env, "the evaluator").reset(roads=roads, seed=seeds)
    obs = np.array(obs, copy=True)
    obs[roads] = fresh[roads]
    return obs


def predict_rows(agent: Any, obs: np.ndarray, deterministic: bool = True) -> Any:
    """The agent's action for each road predicted alone (batch-invariant; see
    :func:`hpamoec.agents.runloop.predict_each_row`): a learning agent's own ``predict_rows``
    (the SB3 baselines skip SB3's per-call set-up), any other agent's ``predict`` row by row."""
    from hpamoec.agents.runloop import RunAgent, predict_each_row  # (torch; not at this module's import)

    if isinstance(agent, RunAgent):
        return agent.predict_rows(obs, deterministic)
    return predict_each_row(agent.predict, obs, deterministic)


def run_episodes(agent: Any, env: Any, episodes: int, seed: int = 0, method: str = "",
                 progress: bool = False, deterministic: bool = True,
                 batch_invariant: bool = True, desc: str = "") -> list[dict[str, Any]]:
    """Run ``episodes`` episodes of ``agent.predict(obs, deterministic)`` on the vector ``env``.

    Episode k starts from seed ``seed + k``; returns one row per episode in episode order with
    ``method, seed, episode`` and every metric of ``infos["metrics"]``. ``batch_invariant``:
    predict road by road (:func:`predict_rows`) so the results are bit-identical for any number of
    roads; False predicts the whole batch at once (faster; last-bit differences across B).

    ``progress`` counts decisions (an episode that ends early counts whole), so a slow engine's
    lines still come every few seconds, with the finished episodes beside them; a run that will
    take longer than one progress interval prints its line (its ETA) after its first step.
    ``desc`` names it there (default ``evaluate METHOD``).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    B = env.num_envs
    first = min(B, episodes)
    seeds = [seed + k for k in range(B)]  # roads beyond the episode count run unused episodes
    obs, _ = env.reset(seed=seeds)
    episode_of = np.arange(B)
    active = np.arange(B) < first
    next_k = first
    rows: dict[int, dict[str, Any]] = {}
    bar = None
    if progress:  # a bar on a terminal, plain lines into a file or pipe
        from hpamoec.envs.config import decisions_per_episode
        from hpamoec.utils.progress import progress_bar, progress_seconds

        per_episode = decisions_per_episode(env.config)
        bar = progress_bar(episodes * per_episode, unit="decision", desc=desc or f"evaluate {method}".strip())
        bar.set_postfix({"episodes": f"0/{episodes}"})
        t0 = time.perf_counter()
    try:
        while len(rows) < episodes:
            if batch_invariant:
                action = predict_rows(agent, obs, deterministic)
            else:
                action, _ = agent.predict(obs, deterministic=deterministic)
            obs, _, terminated, truncated, infos = env.step(action)
            decided = int(active.sum())  # this step's decisions of counted episodes (the bar's count)
            done = np.logical_and(np.logical_or(terminated, truncated), active)
            if done.any():
                metrics, mask = infos["metrics"], infos["_metrics"]
                again, again_seeds = [], []
                for i in np.flatnonzero(done):
                    if not mask[i]:
                        raise RuntimeError(f"road {i} ended an episode without metrics in infos['metrics']")
                    k = int(episode_of[i])
                    rows[k] = {"method": method, "seed": seed + k, "episode": k,
                               **{key: float(np.asarray(v)[i]) for key, v in metrics.items() if not key.startswith("_")}}
                    if bar is not None:  # an episode that ended early counts whole
                        decided += max(0, per_episode - int(rows[k]["steps"]))
                        bar.set_postfix({"episodes": f"{len(rows)}/{episodes}",
                                         **{key: rows[k][key] for key in ("AR", "AS", "CR_episode") if key in rows[k]}})
                    if next_k < episodes:
                        episode_of[i] = next_k
                        again.append(int(i))
                        again_seeds.append(seed + next_k)
                        next_k += 1
                    else:
                        active[i] = False
                if again:
                    obs = _reset_roads(env, np.asarray(again, dtype=np.int64), again_seeds, obs)
            if bar is not None:
                started = bar.n == 0
                bar.update(decided)
                if started and (time.perf_counter() - t0) * episodes * per_episode / bar.n >= progress_seconds():
                    bar.refresh()  # a long one says its ETA now, at its first step's pace
    finally:
        if bar is not None:
            bar.close()
    return [rows[k] for k in range(episodes)]


# validation episodes (training-time model selection) start from seed VAL_SEED + k; test episodes
# from the sweep's eval_seed (1,000,000) + k and training resets from seed + steps, far below both
VAL_SEED = 2_000_000
EVAL_EVERY, VAL_EPISODES = 10_000, 20  # the CLI defaults (docs/experiments.md)


def check_test_apart_from_validation(eval_seed: int, episodes: int, eval_every: int, val_episodes: int) -> None:
    """Refuse (one line) test episodes ``eval_seed + k`` that overlap the validation episodes
    ``VAL_SEED + k`` which choose best.pt, when validation is on (``eval_every > 0``): a best
    checkpoint tested on its own selection episodes would be scored on what picked it."""
    if eval_every > 0 and eval_seed < VAL_SEED + val_episodes and VAL_SEED < eval_seed + episodes:
        raise ValueError(f"--eval-seed {eval_seed}: test episodes {eval_seed}..{eval_seed + episodes - 1} overlap the "
                         f"validation episodes {VAL_SEED}..{VAL_SEED + val_episodes - 1} that choose best.pt; "
                         f"pick seeds outside them (default {DEFAULT_EVAL_SEED})")


class Validator:
    """``validator(agent)``: the paper's metrics of ``episodes`` greedy episodes (seeds VAL_SEED + k)
    on the run's env, as ``{"val/AR": ..., "val/return_base": ...}`` (RunLoop.set_validation).
    The same episodes every time, with no random draw, so a resumed run validates exactly as an
    uninterrupted one. ``progress``: show its decisions as evaluation does (run_episodes)."""

    def __init__(self, method: str, env_config: Mapping[str, Any] | None, episodes: int = VAL_EPISODES,
                 engine: str = "ours", progress: bool = False, note: str | None = None):
        require_at_least("val_episodes", episodes)
        self.method, self.episodes, self.progress = method, int(episodes), bool(progress)
        self.note = note  # said on stderr when the first validation runs (not before the run's own checks)
        self.env = make_eval_env(method, env_config, min(16, self.episodes), engine=engine)

    def __call__(self, agent: Any) -> dict[str, float]:
        if self.note:
            print(f"hpamoec train: {self.note}", file=sys.stderr, flush=True)
            self.note = None
        rows = run_episodes(agent, self.env, self.episodes, seed=VAL_SEED, method=self.method, batch_invariant=False,
                            progress=self.progress, desc=f"validate {self.method} at {int(agent.num_timesteps):,}")
        return {f"val/{k}": v for k, v in summarize(rows).items()}


def validation_episodes(val_episodes: int, eval_every: int, steps: int) -> int:
    """The episodes of each validation of a run of ``steps`` transitions: ``val_episodes``, or for
    a run shorter than one interval (its only validation is at its end) the same share of them as
    of the interval, ceil(val_episodes * steps / eval_every), at least 1 (docs/experiments.md)."""
    if steps >= eval_every:
        return int(val_episodes)
    return max(1, -(-int(val_episodes) * int(steps) // int(eval_every)))


def attach_validation(agent: Any, method: str, view: Mapping[str, Any], progress: bool = False) -> None:
    """Give a learner (or each population member) its validator from the run's config.json view
    (``train.eval_every``, ``train.val_episodes``, ``train.steps``; 0 or absent = off, as runs
    before validation). A short run that validates on fewer episodes says so on stderr when its
    validation runs, so that a refused resume or run folder still fails in one line."""
    t = view.get("train", {})
    every = int(t.get("eval_every") or 0)
    if every <= 0:
        return None
    asked = int(t.get("val_episodes") or VAL_EPISODES)
    episodes = validation_episodes(asked, every, int(t["steps"]))
    note = None if episodes == asked else (
        f"note: {int(t['steps']):,} transitions are fewer than --eval-every {every:,}: the one validation, at the "
        f"end, runs {episodes} of the {asked} validation episodes (the run's share; docs/experiments.md)")
    agent.loop.set_validation(Validator(method, view.get("env_config"), episodes, t.get("engine", "ours"), progress,
                                        note), every)


def summarize(rows: list[Mapping[str, Any]]) -> dict[str, float]:
    from hpamoec.envs.metrics import aggregate

    return {k: float(v) for k, v in aggregate(rows).items()}


def format_summary(summary: Mapping[str, float], title: str = "") -> str:
    lines = [title] if title else []
    for key, label, fmt in SUMMARY_KEYS:
        if key in summary:
            lines.append(f"  {label:<20s} {fmt.format(summary[key])}")
    if "episodes" in summary:
        lines.append(f"  {'episodes':<20s} {int(summary['episodes'])}")
    return "\n".join(lines)


def write_csv(path: str | Path, rows: list[Mapping[str, Any]]) -> Path:
    """Per-episode CSV, atomically: id columns, then the metric keys in METRIC_KEYS order, then any others."""
    from hpamoec.envs.metrics import METRIC_KEYS
    from hpamoec.utils.io import atomic_write

    keys = list(ID_COLUMNS) + [k for k in METRIC_KEYS if k in rows[0]]
    keys += [k for k in rows[0] if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, restval="")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return atomic_write(path, lambda fh: fh.write(buf.getvalue()), mode="w")


def checkpoint_field(ckpt: str | Path | None, run_dir: str | Path | None = None) -> str | None:
    """The eval JSON's ``checkpoint``: relative to the run folder when it lies in one
    (``checkpoints/latest.pt``: the run folder can move, and no machine path is recorded), else
    the path as given."""
    if ckpt is None:
        return None
    ckpt = Path(ckpt)
    if run_dir is not None:
        try:
            return ckpt.resolve().relative_to(Path(run_dir).resolve()).as_posix()
        except ValueError:
            pass
    return str(ckpt)


def check_observation_layout(trained: Mapping[str, Any] | None, used: Mapping[str, Any], pretrained: str | None,
                             command: str) -> None:
    """``--env-set`` over a model's own env config may change what its observation numbers mean
    (``observation.*``, ``lanes_count``, ``lane_width``, ``speed_limit``: agents/pretrained.py
    ``layout_difference``). A shipped model (``pretrained``) is refused, as docs/zoo.md says; a
    checkpoint of one's own is evaluated (a test of generalisation may want it) with a note."""
    from hpamoec.agents.pretrained import layout_difference

    diff = layout_difference(trained, used) if isinstance(trained, Mapping) else None
    if diff is None:
        return
    if pretrained is not None:
        raise ValueError(f"--pretrained {pretrained}: --env-set changes the observation layout the model was "
                         f"trained on ({diff}); a shipped model is only used on its own layout")
    print(f"hpamoec {command}: note: --env-set changes the observation layout the model was trained on ({diff}); "
          f"its inputs now mean something else than in training", file=sys.stderr)


def check_output_file(path: str | Path, what: str = "--out") -> Path:
    """An output CSV path: not an existing folder, and its parent not a file (one-line ValueError)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder; evaluate writes a CSV file there, e.g. {path / 'sim.csv'}")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise ValueError(f"{what} {path}: {parent} is a file, not a folder")
    return path


def written_by_evaluate(path: Path) -> bool:
    """Whether the existing ``path`` is an output of :func:`evaluate`: a CSV whose header starts with
    :data:`ID_COLUMNS` and holds ``AR``, or the JSON summary beside one (an object with
    ``episodes`` and ``summary``). Judged by the contents, never by the name."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return False
    if path.suffix == ".json":
        try:
            data = json.loads(head)
        except (ValueError, RecursionError):
            return False
        return isinstance(data, dict) and "episodes" in data and "summary" in data
    try:
        header = head.split(b"\n", 1)[0].decode("utf-8").strip().split(",")
    except UnicodeDecodeError:
        return False
    return tuple(header[:len(ID_COLUMNS)]) == ID_COLUMNS and "AR" in header


def check_replaceable(out: Path, overwrite: bool) -> None:
    """``out`` and its JSON summary may be replaced only when they do not exist, were written by
    evaluate (:func:`written_by_evaluate`) or ``overwrite`` says so: another file (notes, a CSV of
    someone else's) is a one-line ValueError naming it, so nothing is lost."""
    for path in (out, out.with_suffix(".json")):
        if path.is_file() and not overwrite and not written_by_evaluate(path):
            raise ValueError(f"--out {out}: {path} exists and is not an evaluation written by hpamoec evaluate "
                             f"(judged by its {'contents' if path.suffix == '.json' else 'header'}); give another "
                             f"--out, or --overwrite to replace it")


def evaluate(agent: Any, method: str, env_config: Mapping[str, Any] | None = None, episodes: int = 200,
             seed: int = DEFAULT_EVAL_SEED, num_envs: int = 16, scenario: str = "sim", progress: bool = False,
             out: str | Path | None = None, extra: Mapping[str, Any] | None = None,
             batch_invariant: bool = True, highd: Mapping[str, Any] | None = None,
             engine: str = "ours") -> dict[str, Any]:
    """Evaluate an agent (anything with ``predict``; the rule driver is attached to the env and
    predicts all roads at once: its NumPy rules are row-wise, so already batch-invariant).

    Returns ``{"rows": [...], "summary": {...}}``; with ``out`` also writes the CSV and the JSON
    summary beside it.
    """
    B = max(1, min(int(num_envs), int(episodes)))
    env = make_eval_env(method, env_config, B, scenario, highd, engine)
    rule = not method_spec(method).learns
    from hpamoec.agents.rule_based import RuleBasedDriver

    if isinstance(agent, RuleBasedDriver):  # (any other policy of the hybrid mode is evaluated as it is)
        agent.set_env(env)  # the rule driver reads the simulator of the env it drives
    t0 = time.perf_counter()
    rows = run_episodes(agent, env, episodes, seed=seed, method=method, progress=progress,
                        batch_invariant=batch_invariant and not rule)
    summary = summarize(rows)
    result: dict[str, Any] = {"rows": rows, "summary": summary, "seconds": time.perf_counter() - t0}
    if out is not None:
        from hpamoec.utils.io import atomic_write_json

        out = check_output_file(out)
        write_csv(out, rows)
        info = {"method": method, "label": method_spec(method).label, "scenario": scenario, "episodes": episodes,
                "seed": seed, "num_envs": B, "engine": engine, "batch_invariant": batch_invariant, "csv": out.name, "summary": summary,
                "env_config": env.config if hasattr(env, "config") else None,
                "highd": {k: str(v) for k, v in dict(highd or {}).items()} or None, **dict(extra or {})}
        atomic_write_json(out.with_suffix(".json"), info)
        result["csv"], result["json"] = out, out.with_suffix(".json")
    return result


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "examples:\n"
        "  hpamoec evaluate runs/sac-h-seed0                  # its checkpoints/latest.pt, 200 episodes\n"
        "  hpamoec evaluate runs/dqn-seed0/checkpoints/step_00100000.pt --episodes 50\n"
        "  hpamoec evaluate runs/dqn-seed0/checkpoints/best.pt  # the best validation (eval/sim_best_...)\n"
        "  hpamoec evaluate --algo rule --episodes 200        # the IDM+MOBIL reference driver\n"
        "  hpamoec evaluate --pretrained hpa-moec --episodes 20  # a shipped model (hpamoec zoo list)\n"
        "Episode k starts from seed SEED + k whatever --num-envs is, so results are reproducible."
    )
    p.add_argument("checkpoint", nargs="?", default=None,
                   help="a run folder (uses RUN_DIR/checkpoints/latest.pt and RUN_DIR/config.json's env) or a "
                        "checkpoint file; omit with --algo rule")
    p.add_argument("--algo", default=None,
                   help="method name; needed only without a checkpoint (--algo rule); with one it must match")
    p.add_argument("--pretrained", default=None, metavar="METHOD",
                   help="evaluate the model of METHOD that ships with the package instead of a checkpoint "
                        "(hpamoec zoo list; docs/zoo.md); writes eval/<method>_<scenario>_pretrained_...")
    add_shared(p, ["--episodes", "--seed", "--engine", "--num-envs", "--out"], {
        "--seed": {"default": DEFAULT_EVAL_SEED,
                   "help": "episode k uses seed SEED + k (default: %(default)s, far from the training seeds)"},
        "--engine": {"help": "traffic engine for --scenario sim: 'ours' (default) or 'highway-env' (docs/engines.md)"},
        "--num-envs": {"help": "roads stepped in parallel; does not change the results (default: %(default)s)"},
        "--out": {"help": "per-episode CSV path (a .json summary is written beside it); default: "
                          "RUN_DIR/eval/<scenario>_seed<SEED>_n<EPISODES>.csv, or eval/<method>_... without a run folder"}})
    p.add_argument("--scenario", choices=SCENARIO_NAMES, default="sim",
                   help="'sim': the simulated highway (default); 'highd': HighD-format recordings replayed "
                        "(hpamoec.data.replay)")
    add_shared(p, ["--highd-dir"], {"--highd-dir": {"help": "--scenario highd: " + ARGUMENTS["--highd-dir"]["help"]}})
    p.add_argument("--recordings", default=None,
                   help="--scenario highd: recording ids, e.g. 1,2 (default: every recording in --highd-dir)")
    p.add_argument("--speed-scale", type=float, default=None,
                   help="--scenario highd: slow-motion factor s in (0, 1] of the replay (ReplayConfig.speed_scale; "
                        "the paper's protocol for real HighD traffic: 1/3 = 0.3333; default 1, real time; "
                        "docs/highd.md)")
    add_shared(p, ["--env-set"], {"--env-set": {"help": ARGUMENTS["--env-set"]["help"] + "; applied over the run's "
                                                        "training env config"}})
    p.add_argument("--batch-invariant", action=argparse.BooleanOptionalAction, default=True,
                   help="predict road by road so results are bit-identical for any --num-envs (default: on; "
                        "--no-batch-invariant predicts all roads at once: faster, last-bit differences across B)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out file (or the .json beside it) that evaluate did not write "
                        "(default: refused; an earlier evaluation's CSV is replaced)")
    add_shared(p, ["--device", "--torch-threads", "--progress", "--debug"],
               {"--device": {"default": "cpu", "help": "torch device for the policy (default: %(default)s)"}})


def _refuse_other_settings(out: Path, new: Mapping[str, Any]) -> None:
    """The default output file of ``hpamoec evaluate`` is named by scenario, checkpoint, seed and
    episode count only: one that holds an evaluation under other settings (``new``'s keys as its
    JSON records them; a JSON without ``env_set`` had none) is refused rather than overwritten."""
    from hpamoec.utils.io import read_json
    from hpamoec.utils.runlog import describe_diff, settings_diff

    old = read_json(out.with_suffix(".json"), None)
    if not isinstance(old, Mapping):
        return
    diff = settings_diff({"env_set": [], **old}, new, list(new))
    if diff:
        raise ValueError(f"{out} holds an evaluation under other settings ({describe_diff(diff, 'there')}); give "
                         f"--out FILE to keep both, or delete it to redo it")


def run(args: argparse.Namespace) -> int:
    from hpamoec.agents.resources import MAX_ROADS
    from hpamoec.utils.config import merge_env_overrides, parse_env_overrides, require_at_least
    from hpamoec.utils.device import check_device

    env_over = parse_env_overrides(args.env_set)
    require_at_least("--episodes", args.episodes)
    require_at_least("--num-envs", args.num_envs, maximum=MAX_ROADS)
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: expected an integer >= 0 (episode k uses seed SEED + k)")
    check_device(args.device)
    if args.out is not None:
        check_replaceable(check_output_file(args.out), args.overwrite)
    if args.progress:
        from hpamoec.utils.progress import starting

        starting(f"evaluate {args.checkpoint or args.pretrained or args.algo}: {args.episodes:,} episode(s)")
    run_dir = None
    env_config: dict[str, Any] = {}
    if args.checkpoint is not None and args.pretrained is not None:
        raise ValueError("give a checkpoint or --pretrained METHOD, not both")
    if args.checkpoint is None and args.pretrained is None:
        if args.algo is None:
            raise ValueError("give a run folder / checkpoint, --pretrained METHOD, or --algo rule (or rule-hybrid) for a rule-based driver")
        spec = method_spec(args.algo)
        if spec.learns:
            raise ValueError(f"method {args.algo!r} needs a checkpoint or run folder to evaluate")
        agent, method, ckpt = spec.build(None), args.algo, None
    else:
        from hpamoec.agents.registry import load_agent, resolve_checkpoint, run_env_config

        if args.pretrained is not None:
            from hpamoec.agents.pretrained import load_checked, pretrained_checkpoint

            ckpt = pretrained_checkpoint(args.pretrained)
            agent = load_checked(args.pretrained, ckpt, device=args.device)
        else:
            ckpt = resolve_checkpoint(args.checkpoint)
            agent = load_agent(ckpt, env=None, device=args.device)
        run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else None
        method = agent.config.variant
        method_spec(method)
        env_config, note = run_env_config(ckpt, agent)
        if note:
            print(f"hpamoec evaluate: note: {note}", file=sys.stderr)
        if args.algo is not None and args.algo != method:
            raise ValueError(f"--algo {args.algo!r} but the checkpoint holds method {method!r}")
    trained_env = env_config
    env_config = merge_env_overrides(env_config, env_over)
    if method_spec(method).learns:
        check_observation_layout(trained_env, env_config, args.pretrained, "evaluate")
    highd = {}
    if args.highd_dir is not None:
        highd["highd_dir"] = args.highd_dir
    if args.recordings is not None:
        highd["recordings"] = args.recordings
    if args.speed_scale is not None:
        if args.scenario != "highd":
            raise ValueError("--speed-scale only applies to --scenario highd (the replay's slow motion)")
        highd["replay"] = replay_config(args.speed_scale, "--speed-scale")
    if args.scenario == "highd" and "highd_dir" not in highd:
        raise ValueError("--scenario highd needs --highd-dir DIR (a folder of HighD-format recordings)")
    if args.scenario == "highd" and args.engine != "ours":
        raise ValueError(f"--engine {args.engine} applies to --scenario sim; the highd scenario replays recordings")
    if args.out is not None:
        out = Path(args.out)
    else:
        which = ("_pretrained" if args.pretrained is not None
                 else "" if ckpt is None or Path(ckpt).name == "latest.pt" else f"_{Path(ckpt).stem}")  # best, step_...
        name = f"{args.scenario}{which}_seed{args.seed}_n{args.episodes}.csv"
        out = (run_dir / "eval" / name) if run_dir is not None else Path("eval") / f"{method}_{name}"
    identity = {"engine": args.engine, "batch_invariant": bool(args.batch_invariant),
                "highd": {k: str(v) for k, v in highd.items()} or None, "env_set": sorted(args.env_set or [])}
    if args.out is None:
        check_replaceable(out, args.overwrite)
        _refuse_other_settings(out, identity)
    import contextlib

    from hpamoec.utils.runlog import RUN_MARKER, claim_run_dir

    # a run folder has one writer: an evaluation written into one claims it, so it fails at once (one
    # line) while a train or sweep process is writing that run, rather than both writing its eval/
    # (a folder that train or sweep never marked as theirs is not claimed: nothing of ours writes it)
    inside = (run_dir is not None and (run_dir / RUN_MARKER).is_file()
              and out.resolve().is_relative_to(run_dir.resolve()))
    with claim_run_dir(run_dir) if inside else contextlib.nullcontext():
        res = evaluate(agent, method, env_config, episodes=args.episodes, seed=args.seed, num_envs=args.num_envs,
                       scenario=args.scenario, progress=args.progress, out=out,
                       batch_invariant=args.batch_invariant, highd=highd, engine=args.engine,
                       extra={"checkpoint": checkpoint_field(ckpt, run_dir),
                              "num_timesteps": int(agent.num_timesteps), "env_set": identity["env_set"]})
    title = (f"{method_spec(method).label} on {args.scenario}: {args.episodes} episodes, seeds "
             f"{args.seed}..{args.seed + args.episodes - 1} ({res['seconds']:.1f} s)")
    print(format_summary(res["summary"], title))
    print(f"wrote {res['csv']} and {res['json']}")
    return 0

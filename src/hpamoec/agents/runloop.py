"""One run loop for every learning agent, in the spirit of Stable-Baselines3's ``BaseAlgorithm``.

Two pieces (docs/architecture.md, "agents"):

- :class:`RunLoop` is the run-folder side of training **one** learner: the :class:`RunLogger`
  lifecycle (config.json, progress.csv, episodes.csv, TensorBoard, checkpoints), the logging and
  checkpoint cadences, the progress bar, episode rows, the running means of a progress row and
  the user callback. It holds no model; it calls back into its owner for the values only the
  owner knows (``_log_values``) and to write a checkpoint (``_save_run_checkpoint``). A batched
  population of P agents owns P loops, one per member run folder, and feeds each its members'
  rows, so every member's folder looks exactly like a single run's.
- :class:`RunAgent` is the base class of the agents (HPA-MoEC, the SB3 adapter): ``learn``,
  ``save`` and ``load`` written once. A checkpoint is the agent's own state (what
  ``_state(full)`` declares) plus what the loop adds here: format, config, counters, the loop's
  cadences and running means, the global RNGs and the env snapshot (``snapshot_env``: the one
  place an env is pickled for exact resume).

A subclass declares ``CHECKPOINT_FORMAT`` and ``LABEL`` and implements ``_config_view()``,
``_train(total, callback)`` (calling ``self.loop.after_step(rows)`` after every vector step and
stopping when it returns False), ``_log_values()``, ``_state(full)``, ``_snapshot_target()``,
``_config_from_dict(d)`` and ``_restore(ckpt, cfg, env, restored_env, run_dir)``.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import torch

from hpamoec.utils.safeload import NUMPY_GLOBALS, NUMPY_RANDOM_GLOBALS, Allowed, UnsafeFileError

#: what an env snapshot may name (hpamoec.utils.safeload): NumPy arrays, scalars and generators, a
#: deque, the ufunc ``numpy.maximum`` (an attribute of the sim), and the classes of our env, sim,
#: controllers and HighD replay source (not the data writer's), gymnasium's spaces and highway-env's
#: roads and vehicles (the highway-env engine). A new traffic source's package goes here too
#: (docs/architecture.md, "How to add a traffic source"; tests/envs/test_snapshot_globals.py).
ENV_SNAPSHOT_GLOBALS = Allowed(
    # OneEnvVector (envs/one_env.py) under the name snapshots saved before it moved there gave it
    names=NUMPY_GLOBALS | NUMPY_RANDOM_GLOBALS | {"collections.deque", "numpy.maximum",
                                                  "hpamoec.agents.hpamoec.OneEnvVector"},
    class_packages=("hpamoec.envs", "hpamoec.sim", "hpamoec.control", "hpamoec.data.replay", "hpamoec.data.highd",
                    "hpamoec.data.egos", "gymnasium.spaces", "highway_env.road", "highway_env.vehicle"))


# ---------------------------------------------------------------------------------------------
# acting road by road (batch-invariant evaluation)
# ---------------------------------------------------------------------------------------------
def concat_actions(parts: list[Any]) -> Any:
    """Concatenate batch-format actions along the road axis (tuples leaf by leaf)."""
    if isinstance(parts[0], tuple):
        return tuple(concat_actions([p[j] for p in parts]) for j in range(len(parts[0])))
    return np.concatenate([np.asarray(p).reshape((-1,) + np.shape(p)[1:]) for p in parts], axis=0)


def predict_each_row(predict: Callable[..., Any], obs: np.ndarray, deterministic: bool = True) -> Any:
    """``predict`` one road at a time (batches of 1), concatenated into a batch action.

    A network's output for a row can differ in the last bits with the batch size (the matrix
    kernels change with the shape); predicting every road alone makes an episode's actions, and
    so its metrics, independent of how many roads run beside it.
    """
    return concat_actions([predict(obs[i:i + 1], deterministic=deterministic)[0] for i in range(len(obs))])


# ---------------------------------------------------------------------------------------------
# snapshots: the env and the global RNGs
# ---------------------------------------------------------------------------------------------
def snapshot_env(env: Any) -> tuple[bytes | None, str | None]:
    """``(the env pickled, None)`` for exact resume, or ``(None, why not)`` when it cannot be
    pickled (a resume then continues from a fresh reset seeded with ``seed + num_timesteps``, and
    says so). No env: ``(None, None)``."""
    if env is None:
        return None, None
    try:
        return pickle.dumps(env), None
    except Exception as exc:  # pickle raises PicklingError, TypeError, AttributeError, ... by object
        return None, f"the env cannot be pickled ({type(exc).__name__}: {' '.join(str(exc).split())})"


#: why a checkpoint saved by a stop inside a rollout holds no env snapshot
MID_ROLLOUT = "the run stopped inside a rollout, so the env was ahead of the stored transitions"


_USER_ENV_CLASSES: set[str] = set()  # classes a user declared safe to rebuild (allow_env_classes)


def allow_env_classes(*classes: type) -> None:
    """Declare the user's own env classes safe to rebuild from a checkpoint's env snapshot, as
    ``torch.serialization.add_safe_globals`` does for torch: a snapshot of an env that is not
    hpamoec's (a Gymnasium env of your own under ``HPAMoEC``) is refused until its classes are
    named here, since rebuilding an object runs its class's code (docs/agent.md, "Checkpoints")."""
    for c in classes:
        if not isinstance(c, type):
            raise TypeError(f"allow_env_classes takes classes; got {c!r}")
        _USER_ENV_CLASSES.add(f"{c.__module__}.{c.__qualname__}")


def restore_env(blob: bytes, source: str = "the env snapshot") -> tuple[Any, str | None]:
    """``(the env, None)``, or ``(None, why not)`` when the snapshot cannot be unpickled (e.g. it
    was written by another version of the package, whose classes moved): the resume then goes on
    as from a checkpoint without a snapshot, and says so. The snapshot is read by the restricted
    unpickler (:data:`ENV_SNAPSHOT_GLOBALS`): one naming anything else is refused (UnsafeFileError
    naming ``source``), never unpickled."""
    from hpamoec.utils.safeload import restricted_loads

    try:
        allowed = ENV_SNAPSHOT_GLOBALS | Allowed(names=frozenset(_USER_ENV_CLASSES)) if _USER_ENV_CLASSES \
            else ENV_SNAPSHOT_GLOBALS
        return restricted_loads(blob, allowed, source), None
    except UnsafeFileError:
        raise
    except Exception as exc:  # AttributeError, ModuleNotFoundError, UnpicklingError, ... by cause
        return None, f"its env snapshot cannot be unpickled ({type(exc).__name__}: {' '.join(str(exc).split())[:160]})"


def global_rng_state() -> dict[str, Any]:
    """torch's, CUDA's and NumPy's global generators (SB3 draws from all three)."""
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}


def set_global_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# the last episode's metrics on the progress bar / line, metric -> label (its collision is a flag, not a count)
PROGRESS_KEYS = {"length": "length", "return_total": "return_total", "AR": "AR", "AS": "AS",
                 "collision": "last-ep-collision"}


def _next_due(due: int, step: int, every: int) -> int:
    """The first multiple of ``every`` past ``step`` on the grid ``due + k * every``."""
    return due + every * max(1, math.ceil((step - due + 1) / every))


# ---------------------------------------------------------------------------------------------
# the loop of one learner
# ---------------------------------------------------------------------------------------------
class RunLoop:
    """Logging, checkpoint cadence, progress bar, episode rows and callback of one learner.

    ``owner``: the agent (or a population member's view) with ``num_timesteps``, ``run_dir``,
    ``_log_values()``, ``_save_run_checkpoint()`` and ``lane_events()`` (:meth:`RunAgent.lane_events`). ``defer_checkpoints``: a due checkpoint
    only raises ``checkpoint_due`` and the owner writes it at its next consistent point (SB3:
    the start of a rollout).
    """

    def __init__(self, owner: Any, log_interval: int, checkpoint_every: int, save_step_checkpoints: bool,
                 desc: str = "", defer_checkpoints: bool = False):
        self.owner = owner
        self.log_interval, self.checkpoint_every = int(log_interval), int(checkpoint_every or 0)
        self.save_step_checkpoints, self.desc, self.defer = bool(save_step_checkpoints), desc, defer_checkpoints
        self.next_log, self.next_ckpt = self.log_interval, self.checkpoint_every
        self.acc: dict[str, list[float]] = {}
        self.num_episodes = 0
        self.last_log: dict[str, float] = {}
        self.last_log_step = 0
        self.last_ckpt_step = -1
        self.checkpoint_due = False
        self.stopped = False
        # validation (docs/experiments.md, "Validation and the best checkpoint"): the train command
        # attaches validator(owner) -> {"val/...": mean}; best = the highest val/return_base
        self.validator: Callable[[Any], Mapping[str, float]] | None = None
        self.eval_every = 0
        self.next_val = 0
        self.best_val, self.best_step, self.last_val_step = -math.inf, -1, -1
        self.pending_val: dict[str, float] = {}
        self.total = 0  # the step count learn() trains to (set by open)
        # what the checkpoint this learner was loaded from recorded of its run folder (RunLogger.record:
        # the logs' data rows, config.json's train settings); None: a fresh learner or an older checkpoint
        self.resume_record: Mapping[str, Any] | None = None
        self.callback: Callable[[Any], Any] | None = None
        self.logger = None
        self._bar = None
        self._t_interval = (time.perf_counter(), 0)
        self._lane_mark: tuple[int, dict[str, int]] | None = None  # (step, event totals) at the last row

    # -------------------------------------------------------------- lifecycle
    def open(self, config: Mapping[str, Any], total: int, progress_bar: bool, callback=None) -> None:
        step = int(self.owner.num_timesteps)
        if self.owner.run_dir is not None and self.logger is None:
            from hpamoec.utils.runlog import RunLogger

            rows = (self.resume_record or {}).get("log_rows") if step else None
            self.logger = RunLogger(self.owner.run_dir, resume_step=step or None, log_rows=rows)
            self.logger.write_config(dict(config))
        if progress_bar:  # a tqdm bar on a terminal, else a plain line every N seconds (utils/progress.py)
            from hpamoec.utils.progress import progress_bar as make_bar

            self._bar = make_bar(total, initial=step, unit="step", desc=self.desc)
        self.callback, self.stopped, self.total = callback, False, int(total)
        self._t_interval = (time.perf_counter(), step)
        if self._lane_mark is None:
            self._lane_mark = (step, dict(self.owner.lane_events()))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.logger is not None:
            self.logger.close()
            self.logger = None

    # -------------------------------------------------------------- per step
    def accumulate(self, values: Mapping[str, float]) -> None:
        """Values whose means over the interval go into the next progress row."""
        for k, v in values.items():
            self.acc.setdefault(k, []).append(float(v))

    def episode(self, env_index: int, row: Mapping[str, Any]) -> None:
        """One finished training episode: an episodes.csv row and the ``objective/...`` means."""
        full = {"env": int(env_index), "episode": self.num_episodes, **row}
        self.num_episodes += 1
        if self.logger is not None:
            self.logger.log_episode(self.owner.num_timesteps, full)
        self.accumulate({f"objective/{k}": float(v) for k, v in full.items() if k not in ("env", "episode")})

    def after_step(self, episodes: Iterable[tuple[int, Mapping[str, Any]]] = ()) -> bool:
        """After every vector step: episode rows, bar, validation, progress row and checkpoint when
        due, then the user callback. Returns False when the callback asked to stop."""
        episodes = list(episodes)
        for i, row in episodes:
            self.episode(i, row)
        n = int(self.owner.num_timesteps)
        if self._bar is not None:
            if episodes:  # the last finished episode's metrics beside the step count
                last = episodes[-1][1]
                self._bar.set_postfix({label: last[k] for k, label in PROGRESS_KEYS.items() if k in last}, refresh=False)
            self._bar.update(n - self._bar.n)
        # validation before the progress row, so its val/ values land in this step's row; the last
        # one at the end of training (n >= total) even off the eval_every grid
        if self.validator is not None and self.eval_every and (
                n >= self.next_val or (n >= self.total and self.last_val_step != n)):
            if n >= self.next_val:
                self.next_val = _next_due(self.next_val, n, self.eval_every)
            self.validate()
        if n >= self.next_log or self.pending_val:
            self.log()
            if n >= self.next_log:
                self.next_log = _next_due(self.next_log, n, self.log_interval)
        if self.checkpoint_every and n >= self.next_ckpt and self.owner.run_dir is not None:
            self.next_ckpt = _next_due(self.next_ckpt, n, self.checkpoint_every)
            self.checkpoint_due = True
            if not self.defer:
                self.owner._save_run_checkpoint()
        if self.callback is not None and self.callback(self.owner) is False:
            self.stopped = True
            return False
        return True

    def set_validation(self, validator: Callable[[Any], Mapping[str, float]], every: int) -> None:
        """Validate every ``every`` transitions (and at the end of learn) with ``validator``."""
        self.validator, self.eval_every = validator, int(every)
        if self.next_val <= 0:
            self.next_val = self.eval_every

    def validate(self) -> dict[str, float]:
        """Run the validator now; a new best ``val/return_base`` writes checkpoints/best.pt (networks
        only). The values go into the next progress row under ``val/``."""
        n = int(self.owner.num_timesteps)
        values = {k: float(v) for k, v in self.validator(self.owner).items()}
        score = values["val/return_base"]
        if score > self.best_val:  # strictly: a tie keeps the earlier checkpoint
            self.best_val, self.best_step = score, n
            if self.logger is not None:
                self.owner._save_best()
        self.last_val_step = n
        self.pending_val = {**values, "val/best_return_base": self.best_val, "val/best_step": float(self.best_step)}
        return self.pending_val

    def log(self) -> dict[str, float]:
        """A progress row: interval means, the owner's values, episode count and throughput."""
        n = int(self.owner.num_timesteps)
        now = time.perf_counter()
        t0, n0 = self._t_interval
        row = {k: float(np.mean(v)) for k, v in sorted(self.acc.items())}
        row["objective/episodes"] = float(len(self.acc.get("objective/length", [])))
        row.update(self.owner._log_values())
        row["train/episodes_total"] = float(self.num_episodes)
        row["train/steps_per_second"] = (n - n0) / max(now - t0, 1e-9)
        row.update(self._lane_rates(n))
        row.update(self.pending_val)
        self.pending_val = {}
        self._t_interval = (now, n)
        self.acc = {}
        self.last_log, self.last_log_step = row, n
        if self.logger is not None:
            self.logger.log(n, row)
        return row

    def _lane_rates(self, n: int) -> dict[str, float]:
        """``lane/<event>``: the training env's lane-change events (envs/actions.py LANE_EVENTS) per
        1,000 decisions since the last progress row (docs/agent.md, "Lane-change signals")."""
        events = self.owner.lane_events()
        if not events:
            return {}
        n0, before = self._lane_mark if self._lane_mark is not None else (0, {})
        decisions = max(n - n0, 1)
        rates = {}
        for k, v in events.items():
            since = before.get(k, 0)
            if v < since:  # the env restarted its counters (a resume without an env snapshot)
                since = 0
            rates[f"lane/{k}"] = 1000.0 * (v - since) / decisions
        self._lane_mark = (n, dict(events))
        return rates

    def save(self, state: Mapping[str, Any], step_state: Mapping[str, Any] | None) -> None:
        """latest.pt and (``save_step_checkpoints``) step_XXXXXXXX.pt through the run logger."""
        assert self.logger is not None, "checkpoints are written inside learn()"
        step = int(self.owner.num_timesteps)
        self.logger.save_checkpoint(state, step, step_state)
        self.last_ckpt_step, self.checkpoint_due = step, False

    # -------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {"next_log": self.next_log, "next_ckpt": self.next_ckpt, "acc": self.acc,
                "validation": {"next": self.next_val, "best": self.best_val, "best_step": self.best_step,
                               "last": self.last_val_step},
                "lane_mark": None if self._lane_mark is None else [self._lane_mark[0], dict(self._lane_mark[1])]}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.next_log, self.next_ckpt, self.acc = state["next_log"], state["next_ckpt"], state["acc"]
        mark = state.get("lane_mark")  # absent in checkpoints from before the lane-change signals
        if mark is not None:
            self._lane_mark = (int(mark[0]), {str(k): int(v) for k, v in mark[1].items()})
        val = state.get("validation")  # absent in checkpoints from before validation
        if val is not None:
            self.next_val, self.best_val = int(val["next"]), float(val["best"])
            self.best_step, self.last_val_step = int(val["best_step"]), int(val["last"])


# ---------------------------------------------------------------------------------------------
# the agents' base
# ---------------------------------------------------------------------------------------------
class RunAgent:
    """``learn``, ``save`` and ``load`` of every learning agent (see the module doc)."""

    CHECKPOINT_FORMAT = ""
    LABEL = ""
    LOG_AT_END = False  # a last progress row at the final step when it fell between log intervals
    # a run resumed to a larger budget: its schedules (step size, exploration) stay on the first
    # budget's length (False) or are measured against the new one (True: SB3's learn(reset_num_timesteps=False))
    SCHEDULES_FOLLOW_NEW_BUDGET = False

    config: Any
    run_dir: Path | None
    num_timesteps: int
    loop: RunLoop
    env: Any = None  # the vector env it trains on (None: loaded without one)
    env_config: Mapping[str, Any] | None = None  # the env it trains on, stored in checkpoints (else env.config)
    # why the full checkpoint this agent was loaded from holds no env snapshot (None: it holds one);
    # a resume then continues on a fresh env, not bit for bit, and experiments/train.py says so
    env_snapshot_note: str | None = None
    _told_no_snapshot = False  # the note that checkpoints go without an env snapshot was printed

    def _init_loop(self, defer_checkpoints: bool = False) -> None:
        cfg = self.config
        self.loop = RunLoop(self, cfg.log_interval, cfg.checkpoint_every, cfg.save_step_checkpoints,
                            desc=cfg.variant, defer_checkpoints=defer_checkpoints)

    @property
    def num_episodes(self) -> int:
        return self.loop.num_episodes

    @property
    def last_log(self) -> dict[str, float]:
        return self.loop.last_log

    # -------------------------------------------------------------- acting
    def predict_rows(self, obs: np.ndarray, deterministic: bool = True) -> Any:
        """The batch action of ``predict`` on each row of ``obs`` alone (:func:`predict_each_row`),
        for evaluation whose numbers must not depend on the number of roads. A subclass may do it
        faster if it gives the same bits."""
        return predict_each_row(self.predict, obs, deterministic)

    # -------------------------------------------------------------- training
    def learn(self, total_timesteps: int | None = None, callback: Callable[[Any], Any] | None = None,
              progress_bar: bool = False):
        """Train until ``num_timesteps`` (transitions over all roads) reaches ``total_timesteps``.

        Continues from the current state, so a loaded checkpoint resumes. ``callback(agent)`` runs
        after every vector step; returning ``False`` stops. Logs and checkpoints go to ``run_dir``.
        """
        total = self._begin_learn(total_timesteps, callback, progress_bar)
        try:
            self._train(total, callback)
            self._end_learn()
        finally:
            self.loop.close()
        return self

    def _begin_learn(self, total_timesteps: int | None, callback: Any, progress_bar: bool) -> int:
        """Open this learner's loop (config.json, logger, bar); returns the target step count. A
        population calls this, then :meth:`_end_learn` and ``loop.close()``, for each member."""
        if self.env is None:
            raise ValueError(f"this agent has no env; load it with {type(self).__name__}.load(path, env=...)")
        total = int(total_timesteps if total_timesteps is not None else self.config.total_timesteps)
        config = {"method": self.config.variant, "agent": dataclasses.asdict(self.config), **self._config_view()}
        self.loop.open(config, total, progress_bar, callback)
        return total

    def _end_learn(self) -> None:
        """A last validation (when one is attached and the final step has none), the last progress
        row (``LOG_AT_END``, or one with the validation) and the final checkpoint of ``learn``."""
        if (self.loop.validator is not None and self.loop.eval_every and not self.loop.stopped
                and self.loop.last_val_step != self.num_timesteps and self.loop.last_log_step != self.num_timesteps):
            self.loop.validate()  # (a learn that ended without a vector step at its total; no row there yet)
        if (self.LOG_AT_END and self.num_timesteps > self.loop.last_log_step) or self.loop.pending_val:
            self.loop.log()
        if self.run_dir is not None and self.loop.last_ckpt_step != self.num_timesteps:
            self._save_run_checkpoint(consistent=self._consistent_at_end())

    def _consistent_at_end(self) -> bool:
        """Whether the env may be snapshotted at the end of learn (a stop mid-rollout may not)."""
        return True

    # -------------------------------------------------------------- checkpoints
    def _checkpoint(self, full: bool = True, consistent: bool = True) -> dict[str, Any]:
        own = self._state(full)
        state: dict[str, Any] = {"format": self.CHECKPOINT_FORMAT, "config": dataclasses.asdict(self.config)}
        state["counters"] = {"num_timesteps": int(self.num_timesteps), "num_episodes": self.loop.num_episodes,
                             **own.pop("counters", {})}
        state.update(own)
        env_config = self.env_config if self.env_config is not None else getattr(self.env, "config", None)
        if isinstance(env_config, Mapping):
            import json

            state["env_config"] = json.loads(json.dumps(dict(env_config), default=list))
        if full:
            state["loop"] = self.loop.state_dict()
            state["rng_global"] = global_rng_state()
            blob, why = snapshot_env(self._snapshot_target()) if consistent else (None, MID_ROLLOUT)
            state["env_pickle"], state["env_snapshot_missing"] = blob, why
            if why is not None and consistent and not self._told_no_snapshot:
                self._told_no_snapshot = True
                print(f"note: {self.LABEL}: {why}; a resume from this run's checkpoints continues from a fresh "
                      f"reset of its env, not bit for bit", file=sys.stderr, flush=True)
        return state

    def _save_best(self) -> None:
        """checkpoints/best.pt: the networks of the best validation so far (as a step checkpoint)."""
        self.loop.logger.save_best(self._checkpoint(full=False))

    def _save_run_checkpoint(self, consistent: bool = True) -> None:
        step_state = self._checkpoint(full=False) if self.loop.save_step_checkpoints else None
        self.loop.save(self._checkpoint(consistent=consistent), step_state)

    def save(self, path: str | Path) -> Path:
        """Write a full checkpoint (own state, RNGs, env snapshot) atomically."""
        from hpamoec.utils.io import atomic_torch_save
        from hpamoec.utils.runlog import checkpoint_header

        state = self._checkpoint()
        return atomic_torch_save(state, path, header=checkpoint_header(state))

    @classmethod
    def load(cls, path: str | Path, env: Any = None, device: str | None = None, run_dir: str | Path | None = None):
        """Restore an agent. ``env=None``: use the env snapshot in the checkpoint when there is one
        (exact resume) or build a prediction-only agent. A given env continues from a fresh reset
        seeded with ``seed + num_timesteps``. ``run_dir`` defaults to the run folder holding
        ``path`` (``RUN_DIR/checkpoints/*.pt``) so ``learn`` keeps logging there.
        """
        from hpamoec.utils.runlog import read_checkpoint

        path = Path(path)
        try:
            return cls._load(path, read_checkpoint(path), env, device, run_dir)
        except UnsafeFileError as exc:  # a pickle inside it (e.g. SB3's replay buffer) named a refused global
            raise UnsafeFileError(str(exc) if str(exc).startswith(str(path)) else f"{path}: {exc}") from None

    @classmethod
    def _load(cls, path: Path, ckpt: Any, env: Any, device: str | None, run_dir: str | Path | None):
        if not isinstance(ckpt, dict) or ckpt.get("format") != cls.CHECKPOINT_FORMAT:
            fmt = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
            raise ValueError(f"{path} is not an {cls.LABEL} checkpoint (format {fmt!r})")
        try:
            cfg = cls._config_from_dict(ckpt["config"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: the stored agent config is not usable ({exc})") from None
        if device is not None:
            cfg = dataclasses.replace(cfg, device=device)
        restored, unreadable = False, None
        if env is None and ckpt.get("env_pickle") is not None:
            env, unreadable = restore_env(ckpt["env_pickle"], f"{path}'s env snapshot")
            restored = env is not None
        own_folder = path.parent.parent if path.parent.name == "checkpoints" else None  # RUN_DIR/checkpoints/*.pt
        if run_dir is None:
            run_dir = own_folder
        agent = cls._restore(ckpt, cfg, env, restored, run_dir)
        agent.env_config = ckpt.get("env_config")
        agent.loop.num_episodes = int(ckpt["counters"]["num_episodes"])
        if "loop" in ckpt:
            if own_folder is not None and run_dir is not None and Path(run_dir).resolve() == own_folder.resolve():
                agent.loop.resume_record = ckpt.get("run_record")  # its logs are the ones the record counted
            agent.loop.load_state_dict(ckpt["loop"])
            set_global_rng_state(ckpt["rng_global"])
            if ckpt.get("env_pickle") is None:
                agent.env_snapshot_note = ckpt.get("env_snapshot_missing") or "the checkpoint holds none"
            elif unreadable is not None:
                agent.env_snapshot_note = unreadable
        agent.loop.last_ckpt_step = agent.loop.last_log_step = agent.num_timesteps
        return agent

    # -------------------------------------------------------------- what a subclass supplies
    def _config_view(self) -> dict[str, Any]:
        """Keys this agent adds to config.json besides ``method`` and ``agent``."""
        return {}

    def _train(self, total: int, callback: Any) -> None:
        raise NotImplementedError

    def _log_values(self) -> dict[str, float]:
        return {}

    def lane_events(self) -> dict[str, int]:
        """The training env's lane-change event totals over its roads since it was built
        (envs/actions.py ``LANE_EVENTS``), for the progress rows' ``lane/*``; {} without an hpamoec
        env (the env's declared ``core``, envs/core.py ``mdp_core``)."""
        from hpamoec.envs.core import mdp_core

        try:
            mode = mdp_core(self.env, "lane_events").action_mode
        except TypeError:
            return {}
        return {k: int(v.sum()) for k, v in mode.events.items()}

    def _state(self, full: bool) -> dict[str, Any]:
        raise NotImplementedError

    def _snapshot_target(self) -> Any:
        return None

    @classmethod
    def _config_from_dict(cls, d: Mapping[str, Any]) -> Any:
        raise NotImplementedError

    @classmethod
    def _restore(cls, ckpt: Mapping[str, Any], cfg: Any, env: Any, restored_env: bool, run_dir: Any):
        raise NotImplementedError

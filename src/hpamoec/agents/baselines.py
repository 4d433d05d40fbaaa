"""The paper's comparison baselines (§IV.C.1) through Stable-Baselines3: DQN, SAC-C, SAC-H, PPO-H.

The algorithms are SB3's own (nothing re-implemented); their settings are frozen configs with
one documented reason per value (agents/sb3_config.py). This module connects them to the batched env
through :class:`hpamoec.envs.SB3VecEnv` (B roads, R_base = omega . [R_safe, R_gen]) and gives them
the same interface and run folder as :class:`hpamoec.agents.HPAMoEC`:

- ``SB3Agent(env, config, run_dir)``, ``learn(total_timesteps, callback=None, progress_bar=False)``
  (trains until ``num_timesteps`` reaches ``total_timesteps``, so a loaded checkpoint resumes),
  ``predict(obs, deterministic=True)``, ``save(path)``, ``SB3Agent.load(path, env=None)``;
- run folder (``hpamoec.utils.runlog``): config.json, progress.csv (SB3's ``train/...`` values,
  ``objective/...`` episode means), episodes.csv (one row per finished training episode with the
  env's metrics), tb/, checkpoints/latest.pt (full: SB3 model zip, replay buffer, RNGs, env
  snapshot; atomic) and checkpoints/step_XXXXXXXX.pt (model only).

========  ===========  ===================  ====================================================
method    SB3 class    env action mode      exploration
========  ===========  ===================  ====================================================
dqn       DQN          meta (Discrete(5))   epsilon-greedy, linearly decayed
sac-c     SAC          continuous (Box(2))  maximum entropy + Gaussian action noise
sac-h     SAC          box-hybrid (Box(3))  maximum entropy
ppo-h     PPO          box-hybrid (Box(3))  Gaussian policy (on-policy)
========  ===========  ===================  ====================================================
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
import torch

from hpamoec.agents import core
from hpamoec.agents.health import SB3_PARAMETERS
from hpamoec.agents.runloop import ENV_SNAPSHOT_GLOBALS, RunAgent
from hpamoec.agents.sb3_config import (SB3_ALGOS, SB3_PRESETS, SB3_RECIPES, SB3Config, make_sb3_config,
                                       parse_ent_coef, sb3_config_class, sb3_config_from_dict)
from hpamoec.agents.spaces import declared_reward_dim
from hpamoec.envs.actions import box_option
from hpamoec.envs.config import resolve_config
from hpamoec.utils.device import library_threads
from hpamoec.utils.safeload import Allowed, restricted_loads

CHECKPOINT_FORMAT = "hpamoec.agents.SB3Agent/1"


# ---------------------------------------------------------------------------------------------
# the step-size schedule (pickled into SB3's model archive under this module's name)
# ---------------------------------------------------------------------------------------------
class LinearLR:
    """SB3 step-size schedule: ``lr`` falling linearly to ``end_factor * lr`` over the run, as torch's
    ``LinearLR(start_factor=1, end_factor)`` (SB3 passes the remaining progress, 1 -> 0)."""

    def __init__(self, lr: float, end_factor: float):
        self.lr, self.end_factor = float(lr), float(end_factor)

    def __call__(self, progress_remaining: float) -> float:
        return self.lr * (self.end_factor + (1.0 - self.end_factor) * progress_remaining)


# ---------------------------------------------------------------------------------------------
# run-folder logging through an SB3 callback
# ---------------------------------------------------------------------------------------------
def _sb3():
    import stable_baselines3 as sb3

    return sb3


class _CaptureWriter:
    """An SB3 ``KVWriter`` that keeps the latest numeric value of each key (no output)."""

    def __init__(self):
        self.values: dict[str, float] = {}

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        for k, v in key_values.items():
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                self.values[k] = float(v)

    def close(self) -> None:
        pass


def _make_logger(capture: _CaptureWriter):
    from stable_baselines3.common.logger import KVWriter, Logger

    class Writer(KVWriter):
        def write(self, key_values, key_excluded, step=0):
            capture.write(key_values, key_excluded, step)

        def close(self):
            pass

    return Logger(folder=None, output_formats=[Writer()])


def _make_callback(agent: "SB3Agent", extra=None):
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        """Feeds the run logger from SB3's loop: episodes every step, progress rows every
        ``log_interval`` transitions, checkpoints at rollout starts (a consistent state: the
        last transition stored, the last training phase done)."""

        def _on_rollout_start(self) -> None:
            if agent.loop.checkpoint_due:
                agent._save_run_checkpoint()

        def _on_step(self) -> bool:
            return agent._on_step(self.locals)

    cb = RunCallback()
    if extra is None:
        return cb
    from stable_baselines3.common.callbacks import CallbackList

    return CallbackList([cb, extra])


# ---------------------------------------------------------------------------------------------
# training health (the HPA family's signals, docs/baselines.md "Training health")
# ---------------------------------------------------------------------------------------------
@torch.no_grad()
def sb3_training_health(model: Any, variant: str, obs: np.ndarray, box_threshold: float) -> dict[str, float]:
    """:func:`core.training_health`'s signals for an SB3 model on the observations ``obs`` [N, 42].

    The critic is DQN's Q-network, SAC's first Q-network (fed the deterministic actor's action) or
    PPO's value network; the actor is SAC's or PPO's policy network (NaN for DQN, which has none).
    ``top_option_share``: DQN's greedy meta action, the option that SAC-H's / PPO-H's deterministic
    ``b`` selects (``box_threshold``), NaN for SAC-C (no options). ``pinned_params``: the deterministic
    action's continuous parameters (SAC-C: both; box-hybrid: ``l``, ``acc``) beyond +-0.99.
    """
    x = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32), device=model.device)
    nan = float("nan")
    algo = type(model).__name__
    if algo == "DQN":
        qnet = model.q_net
        first, actor_first = qnet.q_net[0], None
        z = first(qnet.extract_features(x, qnet.features_extractor))
        options, num_options, params = qnet(x).argmax(dim=1), int(model.action_space.n), None
    else:
        policy = model.policy
        if algo == "SAC":
            action = policy.actor(x, deterministic=True)
            critic = policy.critic
            first, actor_first = critic.q_networks[0][0], policy.actor.latent_pi[0]
            z = first(torch.cat([critic.extract_features(x, critic.features_extractor), action], dim=1))
        else:  # PPO: separate policy and value networks on shared (flatten) features
            action = policy.get_distribution(x).get_actions(deterministic=True).clamp(-1.0, 1.0)
            first, actor_first = policy.mlp_extractor.value_net[0], policy.mlp_extractor.policy_net[0]
            z = first(policy.extract_features(x))
        if variant == "sac-c":
            options, num_options, params = None, 0, action
        else:
            options = torch.as_tensor(box_option(action[:, 0].cpu().numpy(), box_threshold))  # as the env decodes it
            num_options, params = 3, action[:, 1:]
    return {"critic_w1_abs": float(first.weight.abs().mean()),
            "actor_w1_abs": float(actor_first.weight.abs().mean()) if actor_first is not None else nan,
            **core.first_layer_health(z),
            "top_option_share": core.option_share(options, num_options) if options is not None else nan,
            "pinned_params": float((params.abs() > core.PINNED_BOUND).float().mean()) if params is not None else nan,
            **(core.pinned_by_parameter(params, SB3_PARAMETERS["sac-c" if variant == "sac-c" else "box-hybrid"])
               if params is not None else {})}


def newest_observations(model: Any, rows: int) -> np.ndarray:
    """The newest ``rows`` observations an SB3 model trained on, without a random draw: its replay
    buffer (off-policy) or the rollout collected so far (PPO; the last observations before the
    first step of a rollout). [N, obs_dim], N <= rows."""
    buf = getattr(model, "replay_buffer", None)
    if buf is not None:
        n = buf.buffer_size if buf.full else buf.pos
        steps = np.arange(n)[::-1] if not buf.full else (buf.pos - 1 - np.arange(n)) % n
        obs = buf.observations[steps[: -(-rows // buf.n_envs)]]
    elif model.rollout_buffer.pos > 0:
        obs = model.rollout_buffer.observations[: model.rollout_buffer.pos][::-1]
    elif getattr(model, "_last_obs", None) is not None:
        obs = np.asarray(model._last_obs)[None]
    else:
        obs = np.zeros((0, 0))
    if obs.size == 0:
        return np.zeros((0, model.observation_space.shape[-1]), dtype=np.float32)
    return np.asarray(obs, dtype=np.float32).reshape(-1, obs.shape[-1])[:rows]


# ---------------------------------------------------------------------------------------------
# the agent
# ---------------------------------------------------------------------------------------------
def _deterministic_forward(policy: Any) -> Any:
    """The greedy action of one observation tensor, before SB3's rescaling: SAC's actor as its
    ``forward(obs, deterministic=True)`` computes it, without the distribution object (its mode
    is tanh of the mean); any other policy's own ``_predict``."""
    from stable_baselines3.sac.policies import SACPolicy

    if isinstance(policy, SACPolicy) and not policy.actor.use_sde:
        actor = policy.actor
        return lambda o: torch.tanh(actor.mu(actor.latent_pi(actor.extract_features(o, actor.features_extractor))))
    return lambda o: policy._predict(o, deterministic=True)


class SB3Agent(RunAgent):
    """A Stable-Baselines3 baseline with HPA-MoEC's interface and run folder.

    ``env``: an :class:`hpamoec.envs.HighwayVectorEnv` (wrapped into :class:`SB3VecEnv`, which
    scalarises the reward with the env's ``reward.weights`` = omega), an ``SB3VecEnv`` or any SB3
    ``VecEnv``, a single ``HighwayEnv`` (wrapped into a one-env ``DummyVecEnv`` of R_base), or
    None (prediction only, from :meth:`load`). ``run_dir``: where ``learn`` writes the run folder.
    """

    SCHEDULES_FOLLOW_NEW_BUDGET = True  # SB3 measures progress against num_timesteps + the new remainder
    # the method table's contract (hpamoec.agents.methods)
    PRESETS = tuple(SB3_PRESETS)
    RECIPES = SB3_RECIPES
    config_class = staticmethod(sb3_config_class)
    make_config = staticmethod(make_sb3_config)
    CHECKPOINT_FORMAT = CHECKPOINT_FORMAT
    LABEL = "SB3 baseline"
    LOG_AT_END = True

    def __init__(self, env: Any, config: SB3Config | None = None, run_dir: str | Path | None = None,
                 _model: Any = None):
        library_threads()  # one torch thread, as the CLI, unless the process chose its own (utils/device.py)
        self.config = config if config is not None else make_sb3_config("sac-h")
        if self.config.variant not in SB3_ALGOS:
            raise ValueError(f"unknown SB3 baseline {self.config.variant!r}; expected one of {sorted(SB3_ALGOS)}")
        self.algo_name = SB3_ALGOS[self.config.variant]
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.env = _wrap_env(env, self.config.variant) if env is not None else None
        from hpamoec.envs.sb3 import SB3VecEnv

        # the HighwayVectorEnv under an SB3VecEnv: its env is snapshotted for exact resume
        self._own_env = self.env.env if isinstance(self.env, SB3VecEnv) else None
        self._capture = _CaptureWriter()
        self.model = _model if _model is not None else self._build()
        self.model.set_logger(_make_logger(self._capture))
        self._init_loop(defer_checkpoints=True)  # checkpoints at rollout starts (a consistent state)

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps)

    def _policy_kwargs(self) -> dict[str, Any]:
        cfg = self.config
        act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "leaky_relu": torch.nn.LeakyReLU}[cfg.activation]
        layers = [int(h) for h in cfg.hidden_sizes]
        if self.algo_name == "SAC":
            arch: Any = dict(pi=layers, qf=layers)  # actor and both critics: 3 x 256
        elif self.algo_name == "PPO":
            arch = dict(pi=layers, vf=layers)  # separate actor and value networks of the same shape
        else:
            arch = layers
        return dict(net_arch=arch, activation_fn=act)

    def _build(self):
        if self.env is None:
            raise TypeError("SB3Agent needs an env to build a new model (use SB3Agent.load for prediction only)")
        sb3 = _sb3()
        cfg = self.config
        lr = cfg.learning_rate if cfg.lr_schedule == "constant" else LinearLR(cfg.learning_rate, cfg.lr_end_factor)
        common = dict(policy="MlpPolicy", env=self.env, learning_rate=lr, gamma=cfg.gamma,
                      batch_size=cfg.batch_size, policy_kwargs=self._policy_kwargs(), seed=cfg.seed,
                      device=cfg.device, verbose=0)
        if self.algo_name == "DQN":
            # SB3's DQN soft-updates its target once per vector step (every target_update_interval // B
            # steps), not once per gradient step as SAC does. With B roads an interval below B would
            # update once per B transitions; use tau' = 1 - (1 - tau)^k for the k transitions each
            # update stands for, so the target tracks the online net at the configured per-transition rate.
            n_envs = self.env.num_envs
            interval = max(cfg.target_update_interval, n_envs)
            k = interval // cfg.target_update_interval if cfg.target_update_interval < n_envs else 1
            tau = 1.0 - (1.0 - cfg.tau) ** k
            return sb3.DQN(**common, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts, tau=tau,
                           train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps,
                           target_update_interval=interval,
                           exploration_fraction=cfg.exploration_fraction,
                           exploration_initial_eps=cfg.exploration_initial_eps,
                           exploration_final_eps=cfg.exploration_final_eps, max_grad_norm=cfg.max_grad_norm)
        if self.algo_name == "SAC":
            noise = None
            if cfg.action_noise_std > 0:
                from stable_baselines3.common.noise import NormalActionNoise

                dim = int(np.prod(self.env.action_space.shape))
                # SB3 vectorises it over the B roads (VectorizedActionNoise) in learn().
                noise = NormalActionNoise(np.zeros(dim), cfg.action_noise_std * np.ones(dim))
            return sb3.SAC(**common, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts, tau=cfg.tau,
                           train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps, action_noise=noise,
                           ent_coef=parse_ent_coef(cfg.ent_coef, "ent_coef"),
                           target_entropy=parse_ent_coef(cfg.target_entropy, "target_entropy"))
        n_envs = self.env.num_envs
        n_steps = max(2 if n_envs == 1 else 1, cfg.rollout_steps // n_envs)
        return sb3.PPO(**common, n_steps=n_steps, n_epochs=cfg.n_epochs, gae_lambda=cfg.gae_lambda,
                       clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
                       max_grad_norm=cfg.max_grad_norm)

    @property
    def num_envs(self) -> int:
        return self.env.num_envs if self.env is not None else 0

    # ------------------------------------------------------------------ acting
    def predict(self, obs: Any, deterministic: bool = True):
        """SB3's ``model.predict``: a batch ``[B, 42]`` gives actions ``[B, ...]``, one observation one
        action; ``(action, None)`` as SB3."""
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=deterministic)
        return action, None

    def predict_rows(self, obs: np.ndarray, deterministic: bool = True) -> Any:
        """``model.predict`` of each row of ``obs`` alone (as :meth:`RunAgent.predict_rows`), with
        SB3's per-call set-up done once for the batch: eval mode, the input checks, and for SAC the
        distribution object whose mode is ``tanh(mu)``. Each row meets the tensor operations of
        ``model.predict(row)``, so the actions are the same bits (tests/baselines), in a quarter of
        the time for SAC (``hpamoec bench predict``, docs/performance.md). A stochastic prediction
        goes through ``model.predict`` row by row (DQN's epsilon lives there)."""
        if not deterministic:
            return super().predict_rows(obs, deterministic)
        policy = self.model.policy
        policy.set_training_mode(False)
        obs = np.asarray(obs, dtype=np.float32).reshape((-1, *policy.observation_space.shape))
        forward = _deterministic_forward(policy)
        with torch.no_grad():  # np.array: a fresh row, as SB3's obs_to_tensor makes
            rows = [forward(torch.as_tensor(np.array(obs[i:i + 1])).to(policy.device)) for i in range(len(obs))]
        actions = torch.cat(rows).cpu().numpy().reshape((-1, *policy.action_space.shape))
        if isinstance(policy.action_space, gym.spaces.Box):  # as SB3's BasePolicy.predict
            if policy.squash_output:
                return policy.unscale_action(actions)
            return np.clip(actions, policy.action_space.low, policy.action_space.high)
        return actions

    # ------------------------------------------------------------------ training (the loop: agents/runloop.py)
    def _train(self, total: int, callback: Any) -> None:
        """SB3's own loop; PPO collects whole rollouts, so it may end past ``total`` by up to one
        rollout. An SB3 ``BaseCallback`` is also accepted as ``callback``."""
        native = _is_sb3_callback(callback)
        if native:
            self.loop.callback = None
        remaining = total - self.num_timesteps
        if remaining > 0:
            # reset_num_timesteps=False: SB3 keeps its counters and schedules (progress is measured
            # against num_timesteps + remaining = total) and its last observation.
            self.model.learn(total_timesteps=remaining, callback=_make_callback(self, callback if native else None),
                             reset_num_timesteps=False, log_interval=1, progress_bar=False)

    def _consistent_at_end(self) -> bool:
        return not self.loop.stopped  # a stop mid-rollout leaves the env ahead of the stored transitions

    def _config_view(self) -> dict[str, Any]:
        """This agent's view in config.json (keeps the env keys the train command wrote)."""
        from hpamoec.utils.io import read_json

        data = read_json(self.run_dir / "config.json", {}) if self.run_dir is not None else {}
        return {"env": {**(data or {}).get("env", {}), "num_envs": self.num_envs,
                        "obs_shape": list(self.env.observation_space.shape),
                        "action_space": str(self.env.action_space)},
                "sb3": {"algorithm": self.algo_name, "version": _sb3().__version__}}

    def _on_step(self, loc: dict[str, Any]) -> bool:
        """After every vector step (SB3 ``on_step``): episode rows, then the run loop."""
        infos, dones = loc.get("infos", []), np.asarray(loc.get("dones", []))
        episodes = []
        for i in np.flatnonzero(dones):
            info = infos[i]
            m = {k: float(v) for k, v in info.get("metrics", {}).items()}
            ep = info.get("episode", {})
            row = {"length": int(ep.get("l", m.get("steps", 0)))}
            if "return_safe" in m:
                row.update({"return_0": m["return_safe"], "return_1": m["return_gen"]})
            row["return_total"] = float(ep.get("r", m.get("return_base", float("nan"))))
            row["terminated"] = not bool(info.get("TimeLimit.truncated", False))
            row.update(m)
            episodes.append((int(i), row))
        return self.loop.after_step(episodes)

    def _log_values(self) -> dict[str, float]:
        row = {}
        sb3_vals = {**self._capture.values, **{k: v for k, v in self.model.logger.name_to_value.items()
                                               if isinstance(v, (int, float, np.number))}}
        for k, v in sb3_vals.items():
            if k.startswith(("train/", "rollout/exploration")):
                row[k if k.startswith("train/") else "train/" + k.split("/", 1)[1]] = float(v)
        row.update({f"health/{k}": v for k, v in self.health().items()})
        return row

    def health(self, rows: int = core.HEALTH_ROWS) -> dict[str, float]:
        """:func:`sb3_training_health` on the newest ``rows`` observations the model trained on;
        {} before the first one."""
        obs = newest_observations(self.model, rows)
        if len(obs) == 0:
            return {}
        env_config = self._own_env.config if self._own_env is not None else resolve_config(self.env_config)
        thr = env_config["action"]["box_threshold"]
        return sb3_training_health(self.model, self.config.variant, obs, thr)

    # ------------------------------------------------------------------ persistence (what a checkpoint holds)
    def _model_bytes(self) -> bytes:
        buf = io.BytesIO()
        self.model.save(buf)
        return buf.getvalue()

    def _state(self, full: bool) -> dict[str, Any]:
        state: dict[str, Any] = {"algorithm": self.algo_name, "model_zip": self._model_bytes()}
        if full:
            replay = getattr(self.model, "replay_buffer", None)
            state["replay_buffer"] = pickle.dumps(replay, protocol=pickle.HIGHEST_PROTOCOL) if replay is not None else None
            # SB3's load re-seeds the action space with the run's seed; its random actions (DQN's
            # epsilon-greedy, the warm-up of SAC) must continue where they were instead
            state["action_space_rng"] = self.model.action_space.np_random.bit_generator.state
            # SB3 values not yet in a progress row (e.g. PPO's train/ values recorded after the
            # rollout's dump): the first row after a resume shows them as the run would
            state["sb3_log"] = {"captured": dict(self._capture.values),
                                "pending": {k: float(v) for k, v in self.model.logger.name_to_value.items()
                                            if isinstance(v, (int, float, np.number)) and not isinstance(v, bool)}}
        return state

    def _snapshot_target(self) -> Any:
        return self.env if self._own_env is not None else None

    @classmethod
    def _config_from_dict(cls, d: Mapping[str, Any]) -> SB3Config:
        return sb3_config_from_dict(dict(d))

    @classmethod
    def _restore(cls, ckpt: Mapping[str, Any], cfg: SB3Config, env: Any, restored_env: bool,
                 run_dir: Any) -> "SB3Agent":
        if ckpt.get("algorithm") not in SB3_ALGOS.values():
            raise ValueError(f"the stored algorithm {ckpt.get('algorithm')!r} is not one of {sorted(SB3_ALGOS.values())}")
        algo = getattr(_sb3(), ckpt["algorithm"])
        wrapped = None
        if env is not None:
            wrapped = env if restored_env else _wrap_env(env, cfg.variant)
            if not restored_env:
                wrapped.seed(cfg.seed + int(ckpt["counters"]["num_timesteps"]))
        model = load_sb3_model(algo, ckpt["model_zip"], "its SB3 model archive", env=wrapped, device=cfg.device,
                               force_reset=not restored_env)
        agent = cls(wrapped, cfg, run_dir=run_dir, _model=model)
        if ckpt.get("replay_buffer") is not None and hasattr(model, "replay_buffer"):
            model.replay_buffer = restricted_loads(ckpt["replay_buffer"], SB3_GLOBALS, "its replay buffer")
            model.replay_buffer.device = model.device
        if ckpt.get("action_space_rng") is not None:
            model.action_space.np_random.bit_generator.state = ckpt["action_space_rng"]
        sb3_log = ckpt.get("sb3_log", {})
        agent._capture.values.update(sb3_log.get("captured", {}))
        agent.model.logger.name_to_value.update(sb3_log.get("pending", {}))
        return agent


#: what the pickled entries of an SB3 model archive and a replay buffer may name (docs/baselines.md,
#: "Loading SB3 models"): an env snapshot's globals, torch's device and our activations, and the SB3
#: classes our configs store (policies, buffers, schedules, action noise, train frequency)
SB3_GLOBALS = ENV_SNAPSHOT_GLOBALS | Allowed(names=frozenset({
    "torch.device", "torch.nn.modules.activation.Tanh", "torch.nn.modules.activation.ReLU",
    "torch.nn.modules.activation.LeakyReLU", "hpamoec.agents.baselines.LinearLR",
    "stable_baselines3.dqn.policies.DQNPolicy", "stable_baselines3.sac.policies.SACPolicy",
    "stable_baselines3.common.policies.ActorCriticPolicy",
    "stable_baselines3.common.buffers.ReplayBuffer", "stable_baselines3.common.buffers.RolloutBuffer",
    "stable_baselines3.common.utils.FloatSchedule", "stable_baselines3.common.utils.ConstantSchedule",
    "stable_baselines3.common.utils.LinearSchedule",
    "stable_baselines3.common.noise.NormalActionNoise", "stable_baselines3.common.noise.VectorizedActionNoise",
    "stable_baselines3.common.type_aliases.TrainFreq", "stable_baselines3.common.type_aliases.TrainFrequencyUnit",
}))


def load_sb3_model(algo: Any, model_zip: bytes, source: str, **kwargs: Any) -> Any:
    """``algo.load`` of an SB3 model archive without SB3's cloudpickle: every entry SB3 stored
    pickled (its "data" JSON's ``":serialized:"`` values) is read here by the restricted unpickler
    (:data:`SB3_GLOBALS`) and handed to SB3 as ``custom_objects``, so SB3 unpickles none itself;
    its ``.pth`` members it loads with ``weights_only=True``. An entry naming another global is an
    UnsafeFileError naming ``source`` and the entry."""
    try:
        with zipfile.ZipFile(io.BytesIO(model_zip)) as zf:
            data = json.loads(zf.read("data")) if "data" in zf.namelist() else {}
    except (zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{source} is not a readable SB3 model archive ({' '.join(str(exc).split())[:160]})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{source} is not a readable SB3 model archive (its data is a JSON {type(data).__name__})")
    objects = {}
    for key, item in data.items():
        if isinstance(item, dict) and ":serialized:" in item:
            blob = base64.b64decode(str(item[":serialized:"]).encode())
            objects[key] = restricted_loads(blob, SB3_GLOBALS, f"{source} (its entry {key!r})")
    return algo.load(io.BytesIO(model_zip), custom_objects=objects, **kwargs)


def _wrap_env(env: Any, method: str):
    """The SB3 ``VecEnv`` an agent of ``method`` trains on; refuses an env of another action mode."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

    from hpamoec.agents.methods import method_spec
    from hpamoec.envs.sb3 import SB3VecEnv
    from hpamoec.envs.vector import HighwayVectorEnv
    from hpamoec.envs.wrappers import ScalarizeReward

    if isinstance(env, VecEnv):
        venv = env
        action_type = getattr(env, "action_type", None)  # declared by SB3VecEnv
    elif isinstance(env, HighwayVectorEnv):
        venv, action_type = SB3VecEnv(env), env.action_type
    elif isinstance(env, gym.vector.VectorEnv):
        raise TypeError(
            f"SB3Agent needs the unwrapped HighwayVectorEnv (its SB3VecEnv adapter scalarises the vector "
            f"reward itself), got {type(env).__name__}"
        )
    elif isinstance(env, gym.Env):
        # R_base: scalarise a vector-reward env (a ScalarizeReward declares reward_dim = 1)
        single = ScalarizeReward(env) if declared_reward_dim(env) > 1 else env
        venv = DummyVecEnv([lambda: single])
        try:
            action_type = env.get_wrapper_attr("action_type")
        except AttributeError:
            action_type = None
    else:
        raise TypeError(f"env must be a HighwayVectorEnv, an SB3 VecEnv or a gymnasium.Env, got {type(env).__name__}")
    want = method_spec(method).action_type
    if action_type is not None and action_type != want:
        raise ValueError(f"method {method!r} drives the {want!r} action mode; the env has action.type={action_type!r}")
    return venv


def _is_sb3_callback(cb: Any) -> bool:
    if cb is None:
        return False
    from stable_baselines3.common.callbacks import BaseCallback

    return isinstance(cb, BaseCallback)

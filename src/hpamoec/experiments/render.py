"""``hpamoec render``: write one episode of any method (or a random / rule policy) to GIF or MP4.

The policy acts on a single :class:`~hpamoec.envs.HighwayEnv` with ``render_mode="rgb_array"``
once per decision step (deterministic, as in evaluation); a frame is drawn after **every
simulation tick** (15 per second by default), so the video plays in real time at
``--fps 15`` and shows the guiding path of the current decision. The env steps all ticks of a
decision inside ``step``; the frames are taken by wrapping its traffic source's ``step`` (one
call per tick) for the duration of the episode, so the env itself is unchanged.

The episode lasts ``--seconds`` (the env's ``duration`` is set to it) or ends earlier on a
collision or road departure; the last frame is then held for one second.
"""

from __future__ import annotations

import argparse
import sys
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from hpamoec.agents.methods import METHODS, env_config_for, method_spec
from hpamoec.experiments.cli_args import add_shared


class RandomPolicy:
    """Uniform random actions of the env's action space (seeded)."""

    def __init__(self, env: Any, seed: int = 0):
        self.space = env.action_space
        self.space.seed(seed)

    def predict(self, obs: Any, deterministic: bool = True):
        return self.space.sample(), None


def load_policy(source: str | None, algo: str | None, random: bool, seed: int, device: str = "cpu",
                pretrained: str | None = None):
    """``(policy or None, method, env_config)``; the rule driver and the random policy are built
    once the env exists (``policy`` None). ``pretrained``: a method of the model zoo (docs/zoo.md)."""
    if random:
        if source is not None or pretrained is not None or algo not in (None, "random"):
            raise ValueError("--random takes no checkpoint, no --pretrained and no --algo")
        return None, "random", {}
    if pretrained is not None:
        if source is not None:
            raise ValueError("give a checkpoint or --pretrained METHOD, not both")
        from hpamoec.agents.pretrained import load_pretrained

        agent = load_pretrained(pretrained, device=device)
        if algo is not None and algo != pretrained:
            raise ValueError(f"--algo {algo!r} but --pretrained names {pretrained!r}")
        return agent, pretrained, dict(agent.env_config)
    if source is None:
        if algo is None:
            raise ValueError("give a checkpoint / run folder, --pretrained METHOD, --algo rule, or --random")
        if method_spec(algo).learns:
            raise ValueError(f"method {algo!r} needs a checkpoint or run folder to render")
        return None, algo, {}
    from hpamoec.agents.registry import load_agent, resolve_checkpoint, run_env_config

    ckpt = resolve_checkpoint(source)
    agent = load_agent(ckpt, env=None, device=device)
    method = agent.config.variant
    method_spec(method)
    env_config, note = run_env_config(ckpt, agent)
    if note:
        print(f"hpamoec render: note: {note}", file=sys.stderr)
    if algo is not None and algo != method:
        raise ValueError(f"--algo {algo!r} but the checkpoint holds method {method!r}")
    return agent, method, env_config


def record_episode(policy: Any, env: Any, seed: int = 0, on_decision: Callable[[dict], None] | None = None,
                   on_frame: Callable[[int], None] | None = None) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Frames (one per simulation tick, plus the initial state) of one episode and its info.

    ``policy.predict(obs, deterministic=True)`` is asked once per decision step; ``on_frame(n)``
    after each frame drawn, with the count so far.
    """
    sim = env.unwrapped.core.sim
    frames: list[np.ndarray] = []
    original = sim.step

    def step_and_draw(*args, **kwargs):
        original(*args, **kwargs)
        frames.append(env.render())
        if on_frame is not None:
            on_frame(len(frames))

    obs, info = env.reset(seed=seed)
    frames.append(env.render())
    sim.step = step_and_draw  # an instance attribute shadows the method for this episode only
    try:
        done, decisions, info = False, 0, {}
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            decisions += 1
            done = bool(terminated or truncated)
            if on_decision is not None:
                on_decision(info)
    finally:
        del sim.step
    return frames, {"decisions": decisions, "ticks": len(frames) - 1, "metrics": info.get("metrics", {}),
                    "crashed": bool(info.get("crashed", False)), "offroad": bool(info.get("offroad", False))}


def render_episode(source: str | None = None, out: str | Path = "episode.gif", *, algo: str | None = None,
                   random: bool = False, seconds: float = 30.0, seed: int = 0, fps: float | None = None,
                   env_overrides: Mapping[str, Any] | None = None, device: str = "cpu",
                   pretrained: str | None = None, progress: bool = False) -> dict[str, Any]:
    """Record one episode and write it; returns the episode's info with ``path``. ``progress``: the
    frames drawn so far (a bar on a terminal, plain lines otherwise, utils/progress.py), then a
    line before the video is encoded."""
    import gymnasium as gym

    import hpamoec  # noqa: F401  (registers hpamoec/Highway-v0)
    from hpamoec.envs.render import check_video_writer, write_video
    from hpamoec.utils.config import merge_env_overrides

    if not seconds > 0 or not math.isfinite(seconds):
        raise ValueError(f"--seconds must be a finite number > 0, got {seconds}")
    if fps is not None and not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"--fps {fps:g}: expected a finite number of frames per second > 0 (omit it for real time)")
    out = Path(out)
    if out.is_dir():
        raise ValueError(f"--out {out} is a folder; give a .gif or .mp4 file path")
    check_video_writer(out)
    if "duration" in (env_overrides or {}):
        raise ValueError("--env-set duration and --seconds set the same thing (the clip's length); give --seconds")
    policy, method, env_config = load_policy(source, algo, random, seed, device, pretrained)
    trained_env = env_config
    env_config = merge_env_overrides(env_config, {**dict(env_overrides or {}), "duration": float(seconds)})
    if policy is not None:
        from hpamoec.experiments.evaluate import check_observation_layout

        check_observation_layout(trained_env, env_config, pretrained, "render")
    if method != "random":
        env_config = env_config_for(method, env_config)
    # the frames carry the method's name, the clock, the target lane and a key, unless --env-set says otherwise
    user_render = dict((env_overrides or {}).get("render") or {})
    caption = METHODS[method].label if method in METHODS else method
    env_config = {**env_config, "render": {**dict(env_config.get("render") or {}), "annotate": True, "caption": caption,
                                           **user_render}}
    env = gym.make("hpamoec/Highway-v0", config=env_config, render_mode="rgb_array")
    if method in METHODS and not method_spec(method).learns:  # a rule-based driver: built on the env it drives
        policy = method_spec(method).build(env)
    elif method == "random":
        policy = RandomPolicy(env, seed)
    tick_hz = float(env.unwrapped.config["simulation_frequency"])
    bar = None
    if progress:
        from hpamoec.utils.progress import progress_bar

        bar = progress_bar(int(round(seconds * tick_hz)) + 1, initial=1, unit="frame", desc=f"render {method}")
    try:
        frames, info = record_episode(policy, env, seed=seed, on_frame=None if bar is None else
                                      (lambda n: bar.update(n - bar.n)))
    finally:
        if bar is not None:
            bar.close()
    fps = float(fps) if fps is not None else tick_hz
    if info["crashed"] or info["offroad"]:
        frames += [frames[-1]] * int(round(fps))  # hold the last frame one second
    if progress:
        print(f"writing {len(frames):,} frames to {out}", flush=True)
    path = write_video(frames, out, fps=fps)
    env.close()
    return {**info, "method": method, "path": path, "frames": len(frames), "fps": fps,
            "seconds_simulated": info["ticks"] / tick_hz}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "examples:\n"
        "  hpamoec render runs/paper/hpa-moec/seed0 --out hpa-moec.gif\n"
        "  hpamoec render --algo rule --seconds 20 --out rule.gif\n"
        "  hpamoec render --pretrained hpa-moec --out hpa-moec.gif  # a shipped model (hpamoec zoo list)\n"
        "  hpamoec render --random --seed 3 --out random.mp4      # MP4 needs imageio-ffmpeg\n"
        "One frame per simulation tick: --fps 15 (the default tick rate) plays in real time."
    )
    p.add_argument("checkpoint", nargs="?", default=None,
                   help="run folder (its checkpoints/latest.pt and config.json's env) or checkpoint file")
    p.add_argument("--algo", default=None, help="'rule' for the IDM+MOBIL driver (without a checkpoint)")
    p.add_argument("--pretrained", default=None, metavar="METHOD",
                   help="the model of METHOD that ships with the package (hpamoec zoo list; docs/zoo.md)")
    p.add_argument("--random", action="store_true", help="uniform random actions (hybrid action mode by default)")
    p.add_argument("--out", default="episode.gif", help="output .gif or .mp4 (default: %(default)s)")
    p.add_argument("--seconds", type=float, default=30.0, help="episode length [s] (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="traffic seed of the episode (default: %(default)s)")
    p.add_argument("--fps", type=float, default=None,
                   help="frames per second of the video (default: the simulation frequency, i.e. real time)")
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE",
                   help="env config override by dotted path (repeatable), e.g. --env-set render.width=900")
    add_shared(p, ["--device", "--torch-threads", "--progress", "--debug"],
               {"--device": {"default": "cpu", "help": "torch device for the policy (default: %(default)s)"}})


def run(args: argparse.Namespace) -> int:
    from hpamoec.utils.config import parse_env_overrides
    from hpamoec.utils.device import check_device

    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: expected an integer >= 0")
    check_device(args.device)
    if args.progress:
        from hpamoec.utils.progress import starting

        starting(f"render {args.checkpoint or args.pretrained or args.algo or 'random'}: {args.seconds:g} s")
    res = render_episode(args.checkpoint, args.out, algo=args.algo, random=args.random, seconds=args.seconds,
                         seed=args.seed, fps=args.fps, env_overrides=parse_env_overrides(args.env_set),
                         device=args.device, pretrained=args.pretrained, progress=args.progress)
    end = "collision" if res["crashed"] else ("road departure" if res["offroad"] else "time limit")
    print(f"{res['method']}: {res['decisions']} decisions, {res['seconds_simulated']:.1f} s simulated "
          f"(ended by {end}); wrote {res['frames']} frames at {res['fps']:g} fps to {res['path']}")
    return 0

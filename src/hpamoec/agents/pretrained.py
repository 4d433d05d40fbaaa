"""Trained policies that ship with the package: the model zoo (docs/zoo.md).

``src/hpamoec/agents/zoo/`` holds, per method, ``<method>.pt`` (the networks of a run's
``checkpoints/best.pt``, with no replay buffer and no optimiser state) and ``<method>.json``, its
model card: method, recipe, preset, budget, seed, the validation and test metrics, the commit
that trained it, and the file's size and SHA-256. The cards are written by ``hpamoec zoo add``
(hpamoec.experiments.zoo) from a finished sweep run, never by hand.

    from hpamoec.agents import load_pretrained
    agent = load_pretrained("hpa-moec")                  # prediction only
    env = gymnasium.make("hpamoec/Highway-v0", config=agent.env_config)

Every failure (a method that does not exist or is not shipped, a missing or damaged file, an env
whose observation layout differs from the model's) is a one-line ``ValueError`` naming the file
or method and the rule.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.utils.extras import install_hint

ZOO_DIR = Path(__file__).with_name("zoo")
CARD_KEYS = ("method", "label", "recipe", "preset", "steps", "seed", "checkpoint", "best_step", "validation", "test",
             "trained_by", "obs_shape", "file", "bytes", "sha256")
# the env config keys that define what the 42 numbers of an observation mean (docs/mdp.md)
LAYOUT_KEYS = ("observation", "lanes_count", "lane_width", "speed_limit")


def pretrained_methods(zoo_dir: str | Path | None = None) -> list[str]:
    """The methods with a model card in the zoo, in the method table's order."""
    folder = Path(zoo_dir) if zoo_dir is not None else ZOO_DIR
    return [m for m in METHODS if (folder / f"{m}.json").is_file()]


def _shipped(zoo_dir: Path) -> str:
    return ", ".join(pretrained_methods(zoo_dir)) or "none"


def model_card(method: str, zoo_dir: str | Path | None = None) -> dict[str, Any]:
    """The model card of ``method`` (ValueError: an unknown method, one not shipped, a damaged card)."""
    folder = Path(zoo_dir) if zoo_dir is not None else ZOO_DIR
    try:
        spec = method_spec(method)
    except ValueError:
        raise ValueError(f"unknown pretrained model {method!r}: the zoo ships {_shipped(folder)}") from None
    if not spec.learns:
        raise ValueError(f"{method!r} is not trained (run it with --algo {method}); the zoo ships {_shipped(folder)}")
    path = folder / f"{method}.json"
    if not path.is_file():
        raise ValueError(f"no pretrained {method} in this install ({path} is missing); the zoo ships {_shipped(folder)}")
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: damaged model card ({exc}); reinstall hpamoec") from None
    missing = [k for k in CARD_KEYS if not isinstance(card, dict) or k not in card]
    if missing:
        raise ValueError(f"{path}: damaged model card (no {', '.join(missing)}); reinstall hpamoec")
    if card["method"] != method:
        raise ValueError(f"{path}: the card is for {card['method']!r}, not {method!r}; reinstall hpamoec")
    return card


def sha256_of(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def pretrained_checkpoint(method: str, zoo_dir: str | Path | None = None) -> Path:
    """The checkpoint file of ``method``'s shipped model, after checking it against its card."""
    folder = Path(zoo_dir) if zoo_dir is not None else ZOO_DIR
    card = model_card(method, folder)
    path = folder / str(card["file"])
    if not path.is_file():
        raise ValueError(f"{path}: the model file of pretrained {method} is missing; reinstall hpamoec")
    if path.stat().st_size != card["bytes"] or sha256_of(path) != card["sha256"]:
        raise ValueError(f"{path}: damaged model file (its size or SHA-256 differs from {method}.json's); "
                         "reinstall hpamoec")
    return path


def layout_difference(model_env: Mapping[str, Any], env_config: Mapping[str, Any]) -> str | None:
    """The first observation-layout key on which two env configs differ ('key: a != b'), else None."""
    def flat(d: Any, prefix: str) -> dict[str, Any]:
        if isinstance(d, Mapping):
            out: dict[str, Any] = {}
            for k, v in d.items():
                out.update(flat(v, f"{prefix}.{k}"))
            return out
        return {prefix: d}

    for key in LAYOUT_KEYS:
        a, b = flat(model_env.get(key), key), flat(env_config.get(key), key)
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return f"{k}: {b.get(k)!r} != the model's {a.get(k)!r}"
    return None


def load_pretrained(method: str, env: Any = None, device: str | None = "cpu", zoo_dir: str | Path | None = None):
    """The shipped model of ``method`` as an agent (prediction only). ``agent.env_config`` is the
    env it was trained on; an ``env`` given must have the same observation layout (ValueError
    otherwise) and is only checked, never stepped."""
    return load_checked(method, pretrained_checkpoint(method, zoo_dir), env, device)


def load_checked(method: str, path: Path, env: Any = None, device: str | None = "cpu"):
    """:func:`load_pretrained` of the file ``path`` that :func:`pretrained_checkpoint` returned."""
    from hpamoec.agents.registry import load_agent

    try:
        agent = load_agent(path, env=None, device=device)
    except ImportError as exc:  # an SB3 model without the extra
        raise ValueError(f"pretrained {method} needs Stable-Baselines3, the baselines extra ({install_hint('baselines')}): "
                         f"{exc}") from None
    except Exception as exc:  # noqa: BLE001 - a file that passed its checksum but does not load
        raise ValueError(f"{path}: pretrained {method} does not load ({type(exc).__name__}: {exc}); "
                         "reinstall hpamoec") from None
    if env is not None:
        unwrapped = getattr(env, "unwrapped", env)
        config = getattr(unwrapped, "config", None)
        shape = tuple(getattr(env, "single_observation_space", env.observation_space).shape)
        want = agent_obs_shape(agent)
        if shape != want:
            raise ValueError(f"pretrained {method}: the env's observations have shape {shape}, the model's {want}")
        diff = layout_difference(agent.env_config, config) if isinstance(config, Mapping) else None
        if diff is not None:
            raise ValueError(f"pretrained {method}: the env's observation layout differs from the model's ({diff}); "
                             "build the env from agent.env_config")
    return agent


def agent_obs_shape(agent: Any) -> tuple[int, ...]:
    """The observation shape an agent was built for (HPA family: ``obs_shape``; SB3: its space)."""
    shape = getattr(agent, "obs_shape", None)
    if shape is None:
        shape = agent.model.observation_space.shape
    return tuple(int(s) for s in shape)

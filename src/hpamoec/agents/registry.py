"""One place that builds and restores the agent of every method of experiments/methods.py.

```python
from hpamoec.agents.registry import make_agent, load_agent, make_method_config
agent = make_agent("sac-h", env, {"learning_rate": 3e-4}, run_dir="runs/sac-h", preset="paper")
agent = load_agent("runs/sac-h")            # a run folder (its checkpoints/latest.pt) or a checkpoint file
```

=========  ================================================  =====================================
family     agent class                                       config (``make_method_config``)
=========  ================================================  =====================================
hpamoec    :class:`hpamoec.agents.HPAMoEC`                   ``hpamoec.agents.make_config(variant, preset)``
sb3        :class:`hpamoec.agents.baselines.SB3Agent`        ``make_sb3_config(method, preset)``
rule       :class:`hpamoec.agents.rule_based.RuleBasedDriver`  ``RuleConfig``
=========  ================================================  =====================================

The env a method needs (action mode, vector or scalar reward) is given by
:func:`hpamoec.experiments.methods.env_config_for`; every family takes the batched
``HighwayVectorEnv`` (vector reward) directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from hpamoec.experiments.methods import METHODS, method_spec

PRESET_NAMES = ("paper", "cpu")


def presets_for(method: str) -> tuple[str, ...]:
    """The preset names a method accepts."""
    family = method_spec(method).family
    if family == "hpamoec":
        from hpamoec.agents.config import PRESETS

        return tuple(PRESETS)
    if family == "sb3":
        from hpamoec.agents.baselines import SB3_PRESETS

        return tuple(SB3_PRESETS)
    return PRESET_NAMES  # the rule-based driver has nothing to size; every preset is the same driver


def config_class(method: str) -> type:
    """The frozen config dataclass of a method (for ``--set`` help and validation)."""
    family = method_spec(method).family
    if family == "hpamoec":
        from hpamoec.agents.config import HPAMoECConfig

        return HPAMoECConfig
    if family == "sb3":
        from hpamoec.agents.baselines import sb3_config_class

        return sb3_config_class(method)
    from hpamoec.agents.rule_based import RuleConfig

    return RuleConfig


def make_method_config(method: str, preset: str = "paper", overrides: Mapping[str, Any] | None = None):
    """The resolved agent config of ``method`` under ``preset`` with ``overrides`` (strings are coerced
    to the field types; ValueError names an unknown key or preset)."""
    spec = method_spec(method)
    if preset not in presets_for(method):
        raise ValueError(f"unknown preset {preset!r} for method {method!r}; expected one of {list(presets_for(method))}")
    if spec.family == "hpamoec":
        from hpamoec.agents.config import make_config

        return make_config(variant=method, preset=preset, overrides=overrides)
    if spec.family == "sb3":
        from hpamoec.agents.baselines import make_sb3_config

        return make_sb3_config(method, preset, dict(overrides or {}))
    from hpamoec.agents.rule_based import make_rule_config

    return make_rule_config(dict(overrides or {}))


def make_agent(method: str, env: Any, config_overrides: Mapping[str, Any] | None = None,
               run_dir: str | Path | None = None, preset: str = "paper", config: Any = None):
    """A new agent of ``method`` on ``env`` (a HighwayVectorEnv built with ``env_config_for(method)``).

    ``config``: an already resolved config (then ``preset`` and ``config_overrides`` must be unset).
    """
    spec = method_spec(method)
    if config is None:
        config = make_method_config(method, preset, config_overrides)
    elif config_overrides:
        raise ValueError("make_agent: give either config or config_overrides, not both")
    if getattr(config, "variant", method) != method:
        raise ValueError(f"make_agent: config is for {config.variant!r}, not {method!r}")
    if spec.family == "hpamoec":
        from hpamoec.agents.hpamoec import HPAMoEC

        return HPAMoEC(env, config, run_dir=run_dir)
    if spec.family == "sb3":
        from hpamoec.agents.baselines import SB3Agent

        return SB3Agent(env, config, run_dir=run_dir)
    from hpamoec.agents.rule_based import RuleBasedDriver

    return RuleBasedDriver(env, config, run_dir=run_dir)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file from a run folder (``RUN_DIR/checkpoints/latest.pt``) or a file path."""
    path = Path(path)
    if path.is_dir():
        ckpt = path / "checkpoints" / "latest.pt"
        if not ckpt.exists():
            raise FileNotFoundError(f"{path} is a folder without checkpoints/latest.pt (not a run folder?)")
        return ckpt
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint or run folder at {path}")
    return path


def checkpoint_method(path: str | Path) -> str:
    """The method name stored in a checkpoint (or run folder)."""
    ckpt = resolve_checkpoint(path)
    fmt, cfg = _read_header(ckpt)
    if fmt.startswith("hpamoec.agents.RuleBasedDriver"):
        return "rule"
    method = cfg.get("variant")
    if method not in METHODS:
        raise ValueError(f"{ckpt}: checkpoint names method {method!r}, which is not in {sorted(METHODS)}")
    return method


def _read_header(ckpt: Path) -> tuple[str, dict]:
    with open(ckpt, "rb") as fh:
        head = fh.read(1)
    if head == b"{":
        import json

        data = json.loads(ckpt.read_text())
        return str(data.get("format")), dict(data.get("config", {}))
    import torch

    data = torch.load(ckpt, map_location="cpu", weights_only=False)
    if not isinstance(data, dict) or "format" not in data:
        raise ValueError(f"{ckpt} is not an hpamoec checkpoint")
    return str(data["format"]), dict(data.get("config", {}))


def load_agent(path: str | Path, env: Any = None, device: str | None = None, run_dir: str | Path | None = None):
    """Restore any method's agent from a checkpoint file or a run folder (see each class's ``load``
    for what ``env=None`` means: exact resume from the env snapshot, else prediction only)."""
    ckpt = resolve_checkpoint(path)
    with open(ckpt, "rb") as fh:
        head = fh.read(1)
    if head == b"{":
        from hpamoec.agents.rule_based import RuleBasedDriver

        return RuleBasedDriver.load(ckpt, env=env, run_dir=run_dir)
    import torch

    fmt = torch.load(ckpt, map_location="cpu", weights_only=False).get("format", "")
    if str(fmt).startswith("hpamoec.agents.SB3Agent"):
        from hpamoec.agents.baselines import SB3Agent

        return SB3Agent.load(ckpt, env=env, device=device, run_dir=run_dir)
    if str(fmt).startswith("hpamoec.agents.HPAMoEC"):
        from hpamoec.agents.hpamoec import HPAMoEC

        return HPAMoEC.load(ckpt, env=env, device=device, run_dir=run_dir)
    raise ValueError(f"{ckpt}: unknown checkpoint format {fmt!r}")

"""Build and restore the agent of any method of the table in :mod:`hpamoec.agents.methods`.

```python
from hpamoec.agents.registry import make_agent, load_agent, make_method_config
agent = make_agent("sac-h", env, {"learning_rate": 3e-4}, run_dir="runs/sac-h", preset="paper")
agent = load_agent("runs/sac-h")            # a run folder (its checkpoints/latest.pt) or a checkpoint file
```

Every function is one line over :class:`~hpamoec.agents.methods.MethodSpec`; the env a method
needs (action mode) is ``method_spec(method).env_config(...)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.utils.runlog import read_checkpoint_header


def config_class(method: str) -> type:
    """The frozen config dataclass of a method (for ``--set`` help and validation)."""
    return method_spec(method).config_class


def make_method_config(method: str, preset: str = "paper", overrides: Mapping[str, Any] | None = None):
    """The resolved agent config of ``method`` under ``preset`` with ``overrides``."""
    return method_spec(method).make_config(preset, overrides)


def make_agent(method: str, env: Any, config_overrides: Mapping[str, Any] | None = None,
               run_dir: str | Path | None = None, preset: str = "paper", config: Any = None):
    """A new agent of ``method`` on ``env``; ``config``: an already resolved config (then
    ``preset`` and ``config_overrides`` must be unset)."""
    spec = method_spec(method)
    if config is not None and config_overrides:
        raise ValueError("make_agent: give either config or config_overrides, not both")
    return spec.build(env, config if config is not None else spec.make_config(preset, config_overrides), run_dir)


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
    """The method name stored in a checkpoint (or run folder), from its header."""
    ckpt = resolve_checkpoint(path)
    method = read_checkpoint_header(ckpt)["method"]
    if method not in METHODS:
        raise ValueError(f"{ckpt}: checkpoint names method {method!r}, which is not in {sorted(METHODS)}")
    return method


def load_agent(path: str | Path, env: Any = None, device: str | None = None, run_dir: str | Path | None = None):
    """Restore any method's agent from a checkpoint file or a run folder (see each class's ``load``
    for what ``env=None`` means: exact resume from the env snapshot, else prediction only)."""
    ckpt = resolve_checkpoint(path)
    return method_spec(checkpoint_method(ckpt)).load(ckpt, env=env, device=device, run_dir=run_dir)


def run_env_config(checkpoint: str | Path, agent: Any = None) -> tuple[dict[str, Any], str | None]:
    """``(env_config, note)``: the env a checkpoint's agent was trained on, never the defaults.

    Inside a run folder (``RUN/checkpoints/X.pt``) it is ``RUN/config.json``'s ``env_config``
    (refused when it disagrees with the copy the checkpoint stores: the folder was edited);
    when that file is missing or damaged, the copy stored in the checkpoint (``agent.env_config``
    or the checkpoint header) with a ``note`` saying so. A checkpoint file outside a run folder
    uses its stored copy. ValueError naming the files when neither exists.
    """
    from hpamoec.utils.runlog import config_disagreement, read_run_config

    ckpt = Path(checkpoint)
    stored = getattr(agent, "env_config", None)
    if stored is None:
        try:
            stored = read_checkpoint_header(ckpt).get("env_config")
        except (ValueError, OSError):
            stored = None
    if ckpt.parent.name == "checkpoints":
        cfg_path = ckpt.parent.parent / "config.json"
        try:
            env_config = dict(read_run_config(cfg_path, required=("env_config",))["env_config"] or {})
        except (FileNotFoundError, ValueError) as exc:
            problem = str(exc)
        else:
            diff = config_disagreement(env_config, stored)
            if diff:
                raise ValueError(f"{cfg_path} and {ckpt} disagree on the env config ({diff}); config.json was edited "
                                 f"after training: restore it (to test on another env, use --env-set)")
            return env_config, None
        if stored is None:
            raise ValueError(f"{problem}; {ckpt} stores no env config either, so the env this agent was trained on "
                             f"is unknown (evaluation never falls back to the defaults): restore {cfg_path}")
        return dict(stored), f"{problem}; using the env config stored in {ckpt}"
    if stored is None:
        raise ValueError(f"{ckpt} stores no env config and is not inside a run folder (RUN/checkpoints/), so the env "
                         f"it was trained on is unknown; evaluate its run folder instead")
    return dict(stored), None

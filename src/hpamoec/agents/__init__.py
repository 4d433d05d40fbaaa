"""HPA-MoEC, its ablations, and the Stable-Baselines3 baselines."""

from hpamoec.agents.config import PRESETS, VARIANTS, HPAMoECConfig, make_config
from hpamoec.agents.hpamoec import HPAMoEC, UpdateStats

__all__ = ["HPAMoEC", "HPAMoECConfig", "UpdateStats", "make_config", "VARIANTS", "PRESETS"]

# Baselines, the rule-based driver and the method registry (lazy: Stable-Baselines3 is an optional
# extra and the rule driver loads the simulator).
_LAZY_EXPORTS = {
    "SB3Agent": "baselines", "make_sb3_config": "baselines", "RuleBasedDriver": "rule_based",
    "RuleConfig": "rule_based", "make_agent": "registry", "load_agent": "registry",
}
__all__ += list(_LAZY_EXPORTS)


def __getattr__(name: str):
    if name in _LAZY_EXPORTS:
        import importlib

        return getattr(importlib.import_module(f"hpamoec.agents.{_LAZY_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'hpamoec.agents' has no attribute {name!r}")

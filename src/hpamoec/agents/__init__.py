"""HPA-MoEC, its ablations, and the Stable-Baselines3 baselines.

Every name is imported on first use, so that reading the method table or a config (the CLI's
``--help``) does not load torch, and Stable-Baselines3 (an optional extra) only when asked for.
"""

_LAZY_EXPORTS = {
    "HPAMoEC": "hpamoec", "UpdateStats": "hpamoec", "HPAMoECConfig": "config", "make_config": "config",
    "VARIANTS": "config", "PRESETS": "config",
    "SB3Agent": "baselines", "make_sb3_config": "sb3_config", "RuleBasedDriver": "rule_based",
    "RuleConfig": "rule_based", "make_agent": "registry", "load_agent": "registry",
    "load_pretrained": "pretrained", "pretrained_methods": "pretrained", "model_card": "pretrained",
}
__all__ = list(_LAZY_EXPORTS)


def __getattr__(name: str):
    if name in _LAZY_EXPORTS:
        import importlib

        return getattr(importlib.import_module(f"hpamoec.agents.{_LAZY_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'hpamoec.agents' has no attribute {name!r}")

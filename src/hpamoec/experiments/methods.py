"""The methods of the paper's comparison: the table lives in :mod:`hpamoec.agents.methods`."""

from hpamoec.agents.methods import METHODS, MethodSpec, env_config_for, method_spec

__all__ = ["METHODS", "MethodSpec", "env_config_for", "method_spec"]

"""HPA-MoEC, its ablations, and the Stable-Baselines3 baselines."""

from hpamoec.agents.config import PRESETS, VARIANTS, HPAMoECConfig, make_config
from hpamoec.agents.hpamoec import HPAMoEC, UpdateStats

__all__ = ["HPAMoEC", "HPAMoECConfig", "UpdateStats", "make_config", "VARIANTS", "PRESETS"]

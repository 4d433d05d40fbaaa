"""Every model that ships in the zoo (docs/zoo.md) loads with no training and no network, agrees
with its card, and drives one episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import hpamoec  # noqa: F401  (registers hpamoec/Highway-v0)
from hpamoec.agents.methods import METHODS
from hpamoec.agents.pretrained import ZOO_DIR, load_pretrained, model_card, pretrained_methods

torch.set_num_threads(1)
SHIPPED = pretrained_methods()
LEARNERS = [m for m, spec in METHODS.items() if spec.learns]


def test_the_zoo_ships_every_learning_method_in_under_5_mib():
    assert SHIPPED == LEARNERS
    files = [p for p in ZOO_DIR.iterdir() if p.is_file()]
    assert {p.name for p in files} == {f"{m}.{ext}" for m in SHIPPED for ext in ("pt", "json")}
    assert sum(p.stat().st_size for p in files) <= 5 * 2**20


@pytest.mark.parametrize("method", SHIPPED)
def test_a_shipped_model_matches_its_card_and_drives_one_episode(method):
    card = model_card(method)
    agent = load_pretrained(method)  # checks the file's size and SHA-256 against the card
    assert agent.config.variant == method and agent.config.seed == card["seed"] == 0
    assert getattr(agent.config, "recipe", card["recipe"]) == card["recipe"]
    assert (card["checkpoint"], card["steps"], card["preset"]) == ("best", 200_000, "cpu")
    assert 0 < card["best_step"] <= card["steps"] + 512 and card["validation"]["episodes"] == 20
    assert card["test"]["sim"]["episodes"] == 200 and card["trained_by"]["sweep"].startswith("results/")
    env = gym.make("hpamoec/Highway-v0", config={**agent.env_config, "duration": 20.0})
    obs, _ = env.reset(seed=1_000_000)
    done, decisions, info = False, 0, {}
    while not done:
        action, _ = agent.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(reward))
        done, decisions = bool(terminated or truncated), decisions + 1
    assert decisions >= 1 and set(info["metrics"]) >= {"AR", "AS", "CR_step"}
    env.close()

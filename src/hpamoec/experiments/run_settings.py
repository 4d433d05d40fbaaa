"""The settings of one training run: :class:`RunSettings`, a frozen dataclass whose field docs are
the help of the flags that set them (experiments/cli_args.py), CleanRL-style.

``train()`` and ``train_population()`` (experiments/train.py) take one; ``hpamoec train`` builds
it from its flags, and a sweep or a front builds one for each of its runs from its settings file
(sweep.json and front.json hold these fields under the same names, :func:`hpamoec.experiments.runs.
run_settings_of`). The defaults are the library's (``train("hpa-moec")``); the commands' flags keep
their own (``--preset cpu``, ``--eval-every 10000``). Where a field sets an agent config field
(seed, steps, checkpoint_every, device) its doc is that field's, so every config, every flag and
this type say the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from hpamoec.agents.config import HPAMoECConfig
from hpamoec.utils.config import doc, field_docs

_AGENT = field_docs(HPAMoECConfig)  # the run fields every agent config shares read the same in all of them


@dataclass(frozen=True)
class RunSettings:
    """What one training run is given: its method, configs and cadences (not where it is written:
    ``train(settings, out=...)``). Checked by ``train`` before anything is written."""

    method: str = doc("method to train: a name of METHODS (agents/methods.py)")
    preset: str = doc("agent preset: 'cpu' (2 x 64 networks, batch 64: HPA-MoEC learns about 170 transitions/s on "
                      "a quiet 2-core CPU, 2 minutes per 20,000) or 'paper' (the paper's 3 x 256, batch 256: about "
                      "6.8 transitions/s there, 8 hours per 200,000-transition run; docs/performance.md)", "paper")
    recipe: str = doc("training recipe: 'paper' (the paper's table: Adam 0.01 / 0.001, Tanh) or 'authors' (the "
                      "authors' public code: Adam 1e-4 decayed linearly to 0.25x, leaky_relu, U(-0.1, 0.1) init; "
                      "the baselines get its step size, schedule and activation; docs/paper-notes.md, 'Training "
                      "recipes')", "paper")
    steps: int | None = doc(f"{_AGENT['total_timesteps'].rstrip('.')}; default: the preset's", None)
    num_envs: int = doc("roads simulated in parallel, B", 16)
    seed: int = doc(_AGENT["seed"], 0)
    overrides: Mapping[str, Any] | None = doc("agent config overrides, key -> value as --set gives them (a key "
                                              "that has its own flag is refused: cli_args.FLAG_KEYS)", None)
    env_overrides: Mapping[str, Any] | None = doc("env config overrides, a nested dict as --env-set builds it", None)
    checkpoint_every: int | None = doc(f"{_AGENT['checkpoint_every'].rstrip('.')}; default: the preset's", None)
    eval_every: int = doc("validate every N transitions (and at the end) on --val-episodes greedy episodes with "
                          "seeds 2,000,000 + k (never a test episode's); the best mean return_base so far is kept "
                          "as checkpoints/best.pt; 0 = off", 0)
    val_episodes: int = doc("validation episodes per validation", 20)
    device: str = doc(_AGENT["device"], "auto")
    engine: str = doc("traffic engine: 'ours' (the batched simulator, default) or 'highway-env' (highway-env's own "
                      "road and vehicles, same MDP; slow, for fidelity checks; docs/engines.md)", "ours")
    torch_threads: int | None = doc("torch/OpenMP threads of the training process (utils/device.py's rule; 0 = "
                                    "torch's default); None: leave the process's (every hpamoec command has set "
                                    "1, or its --torch-threads)", None)


#: One run's field docs. The flags that set a field (cli_args.ARGUMENTS) and the sweep-wide and
#: front-wide configs whose fields set it for every run (SweepConfig, FrontConfig) say what it says.
RUN_DOCS: dict[str, str] = field_docs(RunSettings)


def every_run(name: str) -> str:
    """``RUN_DOCS[name]`` for a config that sets the field for every run it trains."""
    return f"{RUN_DOCS[name].rstrip('.')}; the same for every run"

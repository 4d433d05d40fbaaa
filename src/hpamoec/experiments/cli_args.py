"""The command-line arguments that train, evaluate and sweep share, declared once.

Each shared flag is one entry of :data:`ARGUMENTS`; where a flag sets a field of one run's
settings (:class:`~hpamoec.experiments.run_settings.RunSettings`, whose shared agent fields carry
the agent config's docs) its help text is that field's documentation (``hpamoec.utils.config.doc``),
so the CLI, the run settings and the configs cannot drift apart. A command picks its flags with
:func:`add_shared` and changes only what differs for it (a default, ``required``, a sentence of help).
"""

from __future__ import annotations

import argparse
from typing import Any, Mapping

from hpamoec.experiments.run_settings import RUN_DOCS as _DOCS  # the flags that set a run's field say what it says


def _field(name: str, extra: str = "") -> str:
    return f"{_DOCS[name].rstrip('.')}{extra}"


# --set keys that have a flag of their own. The flag sets them, and config.json, the run folder's
# name and sweep.json record the flag's value, so a --set of one would silently win or lose
# (--set seed=7 over --seeds 0-5 gave six identical "seeds"): refused, naming the flag.
# --set recipe=authors labelled the paper table's settings "authors" (the recipe's values are applied
# by --recipe, not by the label), and --set variant=... an agent of one method as another.
FLAG_KEYS = {"seed": "--seed (sweep and front: --seeds)", "device": "--device",
             "checkpoint_every": "--checkpoint-every", "total_timesteps": "--steps", "recipe": "--recipe",
             "variant": "--algo (sweep and front: --methods)"}


def refuse_flag_keys(overrides: Mapping[str, Any]) -> None:
    """A one-line ValueError for a ``--set`` key in :data:`FLAG_KEYS` (its flag sets it)."""
    for key in overrides:
        if key in FLAG_KEYS:
            raise ValueError(f"--set {key}=...: use {FLAG_KEYS[key]}; a --set of a key that has its own flag is "
                             f"refused, so the run folder and config.json say what ran")


# every road steps at once, so a run ends at the first whole vector step at or past --steps
STEPS_ROUNDING = "rounded up to a multiple of --num-envs (3000 with 16 roads gives 3008)"

# flag -> argparse keywords; "help" may hold {default}-style argparse placeholders
ARGUMENTS: dict[str, dict[str, Any]] = {
    "--preset": {"default": "cpu",
                 "help": _field("preset", " (default: %(default)s)")},
    "--recipe": {"choices": ("paper", "authors"), "default": "paper",
                 "help": _field("recipe", " (default: %(default)s)")},
    "--steps": {"type": int, "default": None, "help": _field("steps")
                + "; " + STEPS_ROUNDING},
    "--num-envs": {"type": int, "default": 16, "help": _field("num_envs", " (default: %(default)s)")},
    "--seed": {"type": int, "default": 0, "help": _field("seed", " (default: %(default)s)")},
    "--episodes": {"type": int, "default": 200, "help": "test episodes (paper: 200; default: %(default)s)"},
    "--out": {"default": None, "help": "output folder"},
    "--set": {"dest": "set_", "action": "append", "default": [], "metavar": "KEY=VALUE",
              "help": "override an agent config field, e.g. --set learning_rate=3e-4 --set hidden_sizes=64,64 "
                      "(repeatable; unknown keys are refused with the list of allowed ones)"},
    "--env-set": {"action": "append", "default": [], "metavar": "KEY=VALUE",
                  "help": "override an env config key by dotted path, e.g. --env-set action.acc_max=2 "
                          "--env-set duration=60 (repeatable; values parsed as JSON when possible; "
                          "reward.weights and the agent's omega are one setting)"},
    "--checkpoint-every": {"type": int, "default": None, "help": _field("checkpoint_every")},
    "--eval-every": {"type": int, "default": 10_000,
                     "help": _field("eval_every", " (default: %(default)s; docs/experiments.md)")},
    "--val-episodes": {"type": int, "default": 20, "help": _field("val_episodes", " (default: %(default)s)")},
    "--device": {"default": "auto", "help": _field("device", " (default: %(default)s)")},
    "--torch-threads": {"type": int, "default": 1, "metavar": "N",
                        "help": "torch/OpenMP threads (default 1, as every hpamoec command: on shared cores 2 threads "
                                "ran the update 2.5-46x and evaluation 10-20x slower, docs/performance.md; 0 = torch's "
                                "default; at most 256)"},
    "--engine": {"choices": ("ours", "highway-env"), "default": "ours",
                 "help": _field("engine")},
    "--highd-dir": {"default": None, "help": "folder of HighD-format recordings (XX_tracks.csv, XX_tracksMeta.csv, "
                                             "XX_recordingMeta.csv)"},
    "--progress": {"action": argparse.BooleanOptionalAction, "default": True,
                   "help": "show progress: a bar on a terminal, else one line every 10 s (HPAMOEC_PROGRESS_SECONDS) "
                           "with steps, rate, ETA and the last episode's metrics (default: on)"},
    "--debug": {"action": "store_true", "help": "show tracebacks instead of one-line errors"},
}


def add_shared(p: argparse.ArgumentParser, flags: list[str], changes: Mapping[str, Mapping[str, Any]] | None = None) -> None:
    """Add the shared ``flags`` to ``p`` in that order; ``changes[flag]`` replaces some keywords."""
    changes = dict(changes or {})
    unknown = set(changes) - set(flags)
    if unknown:
        raise KeyError(f"changes for flags not added: {sorted(unknown)}")
    for flag in flags:
        p.add_argument(flag, **{**ARGUMENTS[flag], **dict(changes.get(flag, {}))})

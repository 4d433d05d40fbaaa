"""``hpamoec zoo``: the trained models that ship with the package (docs/zoo.md).

- ``hpamoec zoo list``: the shipped models with their card's headline numbers;
- ``hpamoec zoo add RUN_DIR --commit SHA --sweep NAME``: (for maintainers) copy a finished sweep
  run's ``checkpoints/best.pt`` into the zoo, stripped to its networks (an SB3 model keeps empty
  optimiser states, which SB3's loader needs), and write its model card from the run's own files:
  config.json (method, recipe, preset, budget, seed), progress.csv (the validation at the best
  step) and eval/<scenario>_best.json (the test metrics of that checkpoint). Nothing on a card is
  typed in except the commit and the sweep's name, which a run folder does not record.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import re
import zipfile
from pathlib import Path
from typing import Any

from hpamoec.experiments.scenarios import SCENARIO_NAMES

# the paper's metrics a card shows (docs/experiments.md), plus the returns and the end causes
CARD_METRICS = ("AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_step", "CR_episode", "collision", "offroad", "return_base",
                "return_safe", "return_gen", "episodes")
ZOO_BUDGET_BYTES = 5 * 2**20  # the zoo's size bound (docs/zoo.md)


def _strip_sb3_zip(model_zip: bytes) -> bytes:
    """The SB3 model archive with every optimiser's state emptied (its param groups kept, so SB3's
    exact-match loader accepts it; Adam re-creates its moments on the first step)."""
    import torch

    from hpamoec.utils.safeload import load_torch

    src, out = zipfile.ZipFile(io.BytesIO(model_zip)), io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename.endswith("optimizer.pth"):
                sd = load_torch(io.BytesIO(data), name=f"the SB3 model archive's {info.filename}")
                buf = io.BytesIO()
                torch.save({"state": {}, "param_groups": sd["param_groups"]}, buf)
                data = buf.getvalue()
            dst.writestr(info.filename, data)
    return out.getvalue()


def network_keys() -> dict[str, set[str]]:
    """Per checkpoint format, the keys of a networks-only checkpoint (a step or best checkpoint)."""
    from hpamoec.agents import baselines, hpamoec

    return {hpamoec.CHECKPOINT_FORMAT: {"format", "config", "counters", "spaces", "actor", "critic", "env_config"},
            baselines.CHECKPOINT_FORMAT: {"format", "config", "counters", "algorithm", "model_zip", "env_config"}}


def stripped_state(best: dict[str, Any], path: Path) -> dict[str, Any]:
    """``best``'s networks only (ValueError naming ``path`` for anything else)."""
    keys = network_keys()
    fmt = best.get("format")
    if fmt not in keys:
        raise ValueError(f"{path}: checkpoint format {fmt!r} is not a zoo model's ({', '.join(keys)})")
    extra = set(best) - keys[fmt]
    if extra:
        raise ValueError(f"{path}: holds {', '.join(sorted(extra))} besides the networks; give checkpoints/best.pt")
    state = dict(best)
    if "model_zip" in state:
        state["model_zip"] = _strip_sb3_zip(state["model_zip"])
    return state


def _validation_at(progress: Path, step: int) -> dict[str, float]:
    """The ``val/*`` means of the validation that chose the best checkpoint (at ``step``): the first
    progress row whose ``val/best_step`` is ``step`` (a validation's values go into the next row)."""
    from hpamoec.utils.runlog import read_log_rows

    for r in read_log_rows(progress)[1]:  # (a file that is not text: a one-line error naming it)
        if r.get("val/best_step") not in (None, "") and int(float(r["val/best_step"])) == step:
            return {m: float(r[f"val/{m}"]) for m in CARD_METRICS if r.get(f"val/{m}") not in (None, "")}
    raise ValueError(f"{progress}: no validation chose step {step} (the best checkpoint's); is it the run's own?")


def build_card(run_dir: Path, commit: str, sweep: str, file: Path, obs_shape: list[int],
               checkpoint_step: int) -> dict[str, Any]:
    """The model card of ``run_dir``'s best checkpoint (trained ``checkpoint_step`` transitions),
    copied to ``file``. Its test JSONs must be of that checkpoint: a run resumed to a larger budget
    after its tests can move best.pt past them, and a card of older numbers would ship new weights."""
    from hpamoec.agents.methods import method_spec
    from hpamoec.agents.pretrained import sha256_of
    from hpamoec.utils.io import read_json
    from hpamoec.utils.runlog import read_run_config

    config = read_run_config(run_dir / "config.json", required=("method", "preset", "train"))
    train = config["train"]
    method = config["method"]
    test: dict[str, Any] = {}
    for scenario in SCENARIO_NAMES:  # sim is required, the others shown when the sweep tested them
        info = read_json(run_dir / "eval" / f"{scenario}_best.json")
        if info is None and scenario == "sim":
            raise ValueError(f"{run_dir / 'eval' / 'sim_best.json'}: missing; test the best checkpoint first "
                             "(a sweep with --eval-every does)")
        if info is None:
            continue
        summary = info["summary"]
        test[scenario] = {"episodes": int(info["episodes"]), "seed": int(info["seed"]),
                          **{m: float(summary[m]) for m in CARD_METRICS if m in summary and m != "episodes"}}
        if int(info["num_timesteps"]) != checkpoint_step:
            raise ValueError(f"{run_dir / 'eval' / f'{scenario}_best.json'}: tests the best checkpoint of step "
                             f"{int(info['num_timesteps']):,}, but checkpoints/best.pt is of step {checkpoint_step:,}; "
                             f"test it again (hpamoec evaluate {run_dir / 'checkpoints' / 'best.pt'} --out "
                             f"{run_dir / 'eval' / f'{scenario}_best.csv'}, with the sweep's --episodes)")
    validation = _validation_at(run_dir / "progress.csv", checkpoint_step)
    return {"method": method, "label": method_spec(method).label, "recipe": train.get("recipe", "paper"),
            "preset": config["preset"], "steps": int(train["steps"]), "seed": int(train["seed"]),
            "checkpoint": "best", "best_step": checkpoint_step,
            "selection": f"the highest mean validation return_base of {int(train['val_episodes'])} episodes "
                         f"(seeds 2,000,000 + k) every {int(train['eval_every']):,} transitions",
            "validation": validation, "test": test,
            "trained_by": {"commit": commit, "sweep": sweep, "run": f"{method}/seed{int(train['seed'])}"},
            "obs_shape": list(obs_shape),
            "file": file.name, "bytes": file.stat().st_size, "sha256": sha256_of(file)}


def add_model(run_dir: str | Path, commit: str, sweep: str, zoo_dir: str | Path | None = None) -> dict[str, Any]:
    """Copy ``run_dir``'s best checkpoint into the zoo and write its card; returns the card."""
    from hpamoec.agents.pretrained import ZOO_DIR
    from hpamoec.utils.io import atomic_torch_save, atomic_write_json
    from hpamoec.utils.runlog import checkpoint_header, read_checkpoint

    if not re.fullmatch(r"[0-9a-f]{7,40}", commit):
        raise ValueError(f"--commit {commit!r}: expected the git commit (7-40 hex digits) the run was trained at")
    run_dir = Path(run_dir)
    best = run_dir / "checkpoints" / "best.pt"
    if not best.is_file():
        raise ValueError(f"{best}: missing; the run needs validation (--eval-every) to have a best checkpoint")
    state = stripped_state(read_checkpoint(best), best)
    folder = Path(zoo_dir) if zoo_dir is not None else ZOO_DIR
    folder.mkdir(parents=True, exist_ok=True)
    method = state["config"]["variant"]
    file, staged = folder / f"{method}.pt", folder / f".{method}.pt.staged"
    from hpamoec.agents.pretrained import agent_obs_shape
    from hpamoec.agents.registry import load_agent

    try:  # staged beside the zoo until its card is made: a refusal leaves the shipped model and card as they were
        atomic_torch_save(state, staged, header={**checkpoint_header(state), "kind": "pretrained"})
        loaded = load_agent(staged, env=None, device="cpu")  # the shipped file must load as it is
        card = {**build_card(run_dir, commit, sweep, staged, list(agent_obs_shape(loaded)),
                             int(state["counters"]["num_timesteps"])), "file": file.name}
        os.replace(staged, file)
    finally:
        staged.unlink(missing_ok=True)
    atomic_write_json(folder / f"{method}.json", card)
    return card


def zoo_bytes(zoo_dir: str | Path | None = None) -> int:
    from hpamoec.agents.pretrained import ZOO_DIR

    folder = Path(zoo_dir) if zoo_dir is not None else ZOO_DIR
    return sum(p.stat().st_size for p in folder.iterdir() if p.is_file()) if folder.is_dir() else 0


def format_table(zoo_dir: str | Path | None = None) -> str:
    from hpamoec.agents.pretrained import model_card, pretrained_methods

    lines = ["method          recipe   preset  steps    seed  best at   val R_base  test sim CR_episode  AS [m/s]",
             "-" * 100]
    for m in pretrained_methods(zoo_dir):
        c = model_card(m, zoo_dir)
        sim = c["test"].get("sim", {})
        lines.append(f"{m:<15} {c['recipe']:<8} {c['preset']:<7} {c['steps']:<8,} {c['seed']:<5} {c['best_step']:<9,} "
                     f"{c['validation'].get('return_base', math.nan):<11.1f} {sim.get('CR_episode', math.nan):<20.1f} "
                     f"{sim.get('AS', math.nan):.2f}")
    lines.append(f"{len(lines) - 2} models, {zoo_bytes(zoo_dir) / 2**20:.2f} MiB (bound {ZOO_BUDGET_BYTES / 2**20:.0f} MiB)")
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("examples:\n"
                "  hpamoec zoo list\n"
                "  hpamoec evaluate --pretrained hpa-moec --episodes 20\n"
                "  hpamoec zoo add runs/authors200k/hpa-moec/seed0 --commit c754757 --sweep results/authors200k")
    sub = p.add_subparsers(dest="zoo_command", metavar="ACTION")  # none: list
    ls = sub.add_parser("list", help="the shipped models and their cards' headline numbers")
    a = sub.add_parser("add", help="(maintainers) ship a finished sweep run's best checkpoint with its model card")
    for q in (ls, a):
        q.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,  # keeps `zoo --debug list`'s
                       help="show tracebacks instead of one-line errors")
    a.add_argument("run_dir", help="a finished sweep run folder (checkpoints/best.pt, eval/*_best.json)")
    a.add_argument("--commit", required=True, help="the git commit the run was trained at")
    a.add_argument("--sweep", required=True, help="the committed results folder of the run's sweep")
    a.add_argument("--zoo-dir", default=None, help="the zoo folder (default: the package's)")


def run(args: argparse.Namespace) -> int:
    if args.zoo_command in (None, "list"):
        print(format_table())
        return 0
    card = add_model(args.run_dir, args.commit, args.sweep, args.zoo_dir)
    print(f"added {card['method']} ({card['bytes'] / 1024:.0f} KiB, best at {card['best_step']:,}); "
          f"zoo {zoo_bytes(args.zoo_dir) / 2**20:.2f} MiB")
    return 0

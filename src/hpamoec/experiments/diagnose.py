"""``hpamoec diagnose``: post-hoc diagnostics of the HPA family's checkpoints on test roads.

Where a run logs its training-health signals on replay rows while it trains (docs/agent.md,
"Training health"), this command measures an existing sweep's checkpoints afterwards, on the
states of the first ``ROADS`` test roads (episode seeds ``DEFAULT_EVAL_SEED + k``, the test
episodes' seeds) with greedy decisions (docs/results.md, "What we observed"). ``--what`` picks
one measurement, one CSV row per (method, seed, step):

- ``options`` (60 decisions): the greedy option's shares ``share_LLC``, ``share_LK``,
  ``share_RLC`` and the largest of them, ``top_option_share`` (option collapse), and the mean
  and std of the chosen option's parameters ``a_l`` (methods that have it) and ``a_acc``;
- ``saturation`` (30 decisions): the critics' first layer on those states: ``w0_abs_mean``
  (mean |w|), ``saturated`` (share of the inputs z beyond +-3, tanh' < 0.01), ``constant_units``
  (share of the units saturated on the same side for every state), ``q_state_std`` (std over
  the states of Q_all(s, o, mu(s)_o), averaged over the options) and ``q_mean``.

The runs are ``RUNS_DIR/<method>/seed<S>`` of the HPA-family methods present and the ``--seeds``
asked for; the checkpoints read are ``checkpoints/step_XXXXXXXX.pt`` at the ``--steps`` below
``--final`` and ``latest.pt``, labelled ``--final`` (the run's ``done.json`` must record that
many transitions). Every run and checkpoint is checked before the first is measured. Roads whose
episode ends restart unseeded, so the states are a sample, not a test. Measured on the CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

ROADS = 16  # the first 16 test episodes
DECISIONS = {"options": 60, "saturation": 30}  # greedy decisions per road, per measurement
STEPS = (20_000, 50_000, 100_000, 150_000)  # the step checkpoints read below --final by default
FINAL = 200_000
OPTION_NAMES = ("LLC", "LK", "RLC")


def hpa_family() -> list[str]:
    """The methods trained by the HPA-MoEC agent class (family ``hpamoec``), in METHODS order."""
    from hpamoec.agents.methods import METHODS

    return [name for name, spec in METHODS.items() if spec.family == "hpamoec"]


def parse_steps(text: str) -> tuple[int, ...]:
    """``--steps 20000,50000`` -> (20000, 50000): step counts >= 1, sorted and unique."""
    try:
        values = tuple(int(part) for part in str(text).split(",") if part.strip())
    except ValueError:
        raise ValueError(f"--steps {text!r}: expected step counts as integers, e.g. 20000,50000,100000") from None
    if not values or any(v < 1 for v in values) or list(values) != sorted(set(values)):
        raise ValueError(f"--steps {text!r}: expected step counts >= 1, sorted and unique, e.g. 20000,50000,100000")
    return values


def greedy_states(agent: Any, method: str, env_config: Any, decisions: int) -> list[tuple[Any, Any]]:
    """``(obs [ROADS, ...], action)`` of ``decisions`` greedy decisions on the first ROADS test roads."""
    import numpy as np

    from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED, make_eval_env

    env = make_eval_env(method, env_config, ROADS)
    obs, _ = env.reset(seed=[DEFAULT_EVAL_SEED + k for k in range(ROADS)])
    seen = []
    for _ in range(decisions):
        action, _ = agent.predict(obs, deterministic=True)
        seen.append((np.array(obs, copy=True), action))
        obs, *_ = env.step(action)
    env.close()
    return seen


def option_usage(agent: Any, method: str, env_config: Any) -> dict[str, float]:
    """The ``options`` row of one checkpoint (module doc)."""
    import numpy as np

    options, params = [], []
    for _, (o, boxes) in greedy_states(agent, method, env_config, DECISIONS["options"]):
        o = np.asarray(o)
        chosen = np.stack([np.asarray(boxes[k]) for k in range(len(boxes))], axis=1)[np.arange(ROADS), o]
        options.append(o)
        params.append(chosen)
    o, p = np.concatenate(options), np.concatenate(params)
    share = np.bincount(o, minlength=len(OPTION_NAMES)) / len(o)
    row = {f"share_{name}": share[k] for k, name in enumerate(OPTION_NAMES)}
    row["top_option_share"] = share.max()
    names = ("a_l", "a_acc") if p.shape[1] == 2 else ("a_acc",)
    for j, name in enumerate(names):
        row[f"{name}_mean"], row[f"{name}_std"] = float(p[:, j].mean()), float(p[:, j].std())
    return row


def critic_saturation(agent: Any, method: str, env_config: Any) -> dict[str, float]:
    """The ``saturation`` row of one checkpoint (module doc)."""
    import numpy as np
    import torch

    from hpamoec.agents import core

    states = [obs for obs, _ in greedy_states(agent, method, env_config, DECISIONS["saturation"])]
    s = torch.as_tensor(np.concatenate(states), dtype=torch.float32)
    critic = agent.critic
    with torch.no_grad():
        mu = agent.actor(s)
        z = core.first_layer_inputs(critic, s, mu)  # [E, K*B, H]: every critic's first layer
        q = core.q_all(critic.q_all_options(s, mu), agent.omega).numpy()  # [B, K]
        w0_abs = float(critic.net.weights[0].abs().mean())
    bound = core.SATURATION_BOUND
    constant = ((z > bound).all(dim=1) | (z < -bound).all(dim=1)).float().mean()  # dim 1: the states
    return {"w0_abs_mean": w0_abs, "saturated": core.first_layer_health(z)["critic_saturated"],
            "constant_units": float(constant), "q_state_std": float(q.std(axis=0).mean()), "q_mean": float(q.mean())}


MEASURES = {"options": option_usage, "saturation": critic_saturation}


def _runs(runs_dir: Path, seeds: Sequence[int]) -> list[tuple[str, int, Path]]:
    """``(method, seed, run_dir)`` of the HPA-family runs in ``runs_dir`` with one of ``seeds``."""
    from hpamoec.experiments.report.inputs import discover_runs

    family = hpa_family()
    found = discover_runs(runs_dir)  # FileNotFoundError naming a missing folder
    runs = [(m, s, found[m][s]) for m in family if m in found for s in seeds if s in found[m]]
    if not runs:
        present = ", ".join(f"{m} (seeds {','.join(map(str, found[m]))})" for m in found) or "none"
        raise ValueError(f"{runs_dir}: no run of the HPA family ({', '.join(family)}) with --seeds "
                         f"{','.join(map(str, seeds))} (folders <method>/seed<S>; runs there: {present}); "
                         f"diagnose reads only the HPA family's checkpoints")
    return runs


def _check_run(run: Path, checkpoints: dict[int, str], final: int) -> None:
    """The run's test env config and every checkpoint exist, and latest.pt is at ``final``."""
    from hpamoec.experiments.runs import step_checkpoints, trained_steps

    sim = run / "eval" / "sim.json"
    if not sim.is_file():
        raise FileNotFoundError(f"{sim}: missing; diagnose takes the test roads' env config from the run's final "
                                f"evaluation (hpamoec sweep writes it)")
    trained = trained_steps(run)
    if trained != final:
        how = "no readable done.json (not finished training?)" if trained is None else \
            f"done.json records {trained} transitions"
        raise ValueError(f"{run}: {how}, but --final {final} labels its checkpoints/latest.pt; pass the run's "
                         f"final step count as --final")
    for step, name in checkpoints.items():
        path = run / "checkpoints" / name
        if not path.is_file():
            kept = ", ".join(str(k) for k in step_checkpoints(run)) or "none"
            raise FileNotFoundError(f"{path}: no such checkpoint (step {step}); --steps names the step checkpoints "
                                    f"read below --final {final} (this run keeps steps: {kept})")


def diagnose(runs_dir: str | Path, what: str, seeds: Sequence[int] = (0, 1, 2), final: int = FINAL,
             steps: Sequence[int] = STEPS, say: Any = None) -> Any:
    """The ``what`` table (a DataFrame, columns method, seed, step and the measurement's) of the
    HPA-family runs of ``runs_dir`` with ``seeds``, at the step checkpoints ``steps`` below
    ``final`` and latest.pt (labelled ``final``). ``say(line)`` hears each checkpoint as it starts."""
    import json

    import pandas as pd

    from hpamoec.agents.registry import load_agent
    from hpamoec.utils.config import require_at_least

    if what not in MEASURES:
        raise ValueError(f"--what {what!r}: expected one of {', '.join(MEASURES)}")
    require_at_least("--final", int(final))
    runs_dir = Path(runs_dir)
    checkpoints = {**{int(s): f"step_{int(s):08d}.pt" for s in steps if int(s) < int(final)}, int(final): "latest.pt"}
    runs = _runs(runs_dir, seeds)
    for _, _, run in runs:
        _check_run(run, checkpoints, int(final))
    rows = []
    for i, (method, seed, run) in enumerate(runs):
        env_config = json.loads((run / "eval" / "sim.json").read_text())["env_config"]
        for step, name in checkpoints.items():
            if say is not None:
                say(f"diagnose {what}: {method}/seed{seed} step {step} ({name}), run {i + 1}/{len(runs)}")
            agent = load_agent(run / "checkpoints" / name, device="cpu", run_dir=run)
            rows.append({"method": method, "seed": seed, "step": step, **MEASURES[what](agent, method, env_config)})
    return pd.DataFrame(rows)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from hpamoec.experiments.cli_args import add_shared

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "examples:\n"
        "  hpamoec diagnose runs/full200k --what options \\\n"
        "      --out results/full200k/diagnostics/option_usage.csv\n"
        "  hpamoec diagnose runs/full200k --what saturation \\\n"
        "      --out results/full200k/diagnostics/critic_saturation.csv\n"
        "  hpamoec diagnose runs/critic-lr-1e-3-50k --what options --final 50000 \\\n"
        "      --out results/critic-lr-1e-3-50k/option_usage.csv\n"
        "\n"
        f"options: {DECISIONS['options']} greedy decisions on each of the first {ROADS} test roads\n"
        "  (seeds 1,000,000 + k); columns method, seed, step, share_LLC, share_LK, share_RLC,\n"
        "  top_option_share, a_l_mean, a_l_std (where the method has a_l), a_acc_mean, a_acc_std.\n"
        f"saturation: {DECISIONS['saturation']} decisions on each of those roads; columns method, seed, step,\n"
        "  w0_abs_mean, saturated, constant_units, q_state_std, q_mean.\n"
        f"Runs: RUNS_DIR/<method>/seed<S> of the HPA family ({', '.join(hpa_family())}) and --seeds;\n"
        "  a method or seed without a folder there is skipped.\n"
        "docs/experiments.md, 'Post-hoc diagnostics'.")
    p.add_argument("runs_dir", metavar="RUNS_DIR", help="a sweep folder with its checkpoints (hpamoec sweep --out)")
    p.add_argument("--what", required=True, metavar="options|saturation",
                   help="'options' (the greedy option's shares and the parameters chosen) or 'saturation' (the "
                        "critics' first layer and Q over the states)")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the CSV to write (floats at 4 significant digits)")
    p.add_argument("--seeds", default="0-2", help="the seeds read, e.g. 0-2 or 0,3 (default: %(default)s)")
    p.add_argument("--final", type=int, default=FINAL,
                   help="the runs' final step count (their done.json's), the step of latest.pt (default: %(default)s)")
    p.add_argument("--steps", default=",".join(str(s) for s in STEPS), metavar="LIST",
                   help="the step checkpoints (checkpoints/step_XXXXXXXX.pt) read besides latest.pt; those at or "
                        "beyond --final are left out (default: %(default)s)")
    add_shared(p, ["--torch-threads", "--debug"])


def run(args: argparse.Namespace) -> int:
    from hpamoec.experiments.flags import parse_seeds
    from hpamoec.utils.io import atomic_write_text

    table = diagnose(args.runs_dir, args.what, seeds=parse_seeds(args.seeds), final=args.final,
                     steps=parse_steps(args.steps), say=lambda line: print(line, flush=True))
    atomic_write_text(args.out, table.to_csv(index=False, float_format="%.4g"))
    print(table.round(3).to_string(index=False))
    print(f"wrote {len(table)} rows to {args.out}")
    return 0

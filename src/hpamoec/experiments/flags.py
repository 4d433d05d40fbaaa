"""The values of the flags that name a sweep's or a front's runs: ``--seeds``, ``--methods``,
``--eval-at`` and ``--set [METHOD:]KEY=VALUE``, parsed and checked before anything is written
(each refusal one line naming the flag). The flags themselves are declared in cli_args.py and by
each command (experiments/sweep.py, front.py, diagnose.py)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from hpamoec.agents.methods import METHODS, method_spec, override_note
from hpamoec.experiments.cli_args import refuse_flag_keys
from hpamoec.utils.config import refuse_quoted_number


def parse_seeds(text: str) -> list[int]:
    """``"0-5"`` -> [0..5]; ``"0,2,7"`` and mixes ``"0-2,9"`` too."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part[1:]:
                lo, hi = part.split("-", 1) if not part.startswith("-") else (part, "")
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"--seeds {text!r}: expected integers and ranges like '0-5' or '0,2,7'") from None
    if not seeds:
        raise ValueError(f"--seeds {text!r}: no seed given")
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds {text!r}: seeds must be >= 0")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise ValueError(f"--seeds {text!r}: seed {twice[0]} is given twice; give each seed once")
    return sorted(seeds)


def parse_eval_at(text: str | None) -> tuple[int, ...] | None:
    """``--eval-at 20000,50000`` -> (20000, 50000); ``none`` -> () (no milestones); None -> None
    (the sweep folder's). The rules (>= 1, <= --steps, sorted, unique) are :func:`check_eval_at`'s."""
    if text is None:
        return None
    if text.strip().lower() == "none":
        return ()
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise ValueError(f"--eval-at {text!r}: expected training budgets as integers, e.g. 20000,50000,100000 "
                         f"(or 'none')") from None
    if not values:
        raise ValueError(f"--eval-at {text!r}: no budget given (e.g. 20000,50000,100000, or 'none')")
    return values


def check_eval_at(eval_at: Sequence[int], steps: int) -> None:
    """--eval-at budgets: integers in [1, --steps], sorted and unique (one-line ValueError naming the flag)."""
    shown = ",".join(str(v) for v in eval_at)
    for v in eval_at:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"--eval-at {shown}: {v!r} is not an integer number of transitions")
        if not 1 <= v <= int(steps):
            raise ValueError(f"--eval-at {shown}: {v} is outside [1, --steps {steps}] (training transitions)")
    if list(eval_at) != sorted(set(eval_at)):
        raise ValueError(f"--eval-at {shown}: the budgets must be sorted and unique")


def parse_methods(text: str | None) -> list[str]:
    """Comma-separated method names (``all`` or no flag: every method), in METHODS order; an empty
    list (``--methods ""``, ``--methods ,``) is refused rather than read as all."""
    if text is None or text.strip() == "all":
        return list(METHODS)
    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise ValueError(f"--methods {text!r}: no method given; name some of {', '.join(METHODS)} or 'all'")
    for m in names:
        method_spec(m)  # ValueError naming the known methods
    return [m for m in METHODS if m in names]


def parse_method_overrides(items: Sequence[str] | None, methods: Sequence[str]) -> dict[str, dict[str, str]]:
    """``--set key=value`` (every learning method) or ``--set METHOD:key=value`` (that method only)
    -> ``{method: {key: value}}`` for the learning methods of the sweep. A method's own value wins
    over a plain one, whatever their order; a key given twice in the same scope is refused."""
    learners = [m for m in methods if method_spec(m).learns]
    plain: dict[str, str] = {}
    scoped: dict[str, dict[str, str]] = {m: {} for m in learners}
    for item in items or []:
        scope, text = None, item
        head = item.split("=", 1)[0]
        if ":" in head:
            scope, text = item.split(":", 1)
            scope = scope.strip()
            method_spec(scope)
        if "=" not in text:
            raise ValueError(f"--set {item!r} must look like key=value or METHOD:key=value")
        key, value = (s.strip() for s in text.split("=", 1))
        if not key:
            raise ValueError(f"--set {item!r}: empty key")
        refuse_quoted_number("--set", key, value)
        if scope is not None and scope not in scoped:
            raise ValueError(f"--set {item!r}: method {scope!r} is not a learning method of this sweep "
                             f"({', '.join(learners) or 'none'})")
        where = scoped[scope] if scope is not None else plain
        if key in where:
            raise ValueError(f"--set {(scope + ':') if scope else ''}{key} is given twice ({where[key]!r}, then "
                             f"{value!r}); give it once")
        where[key] = value
    return {m: {**plain, **scoped[m]} for m in learners}


def validate_overrides(overrides: Mapping[str, Mapping[str, str]], preset: str,
                       env_overrides: Mapping[str, Any] | None = None, recipe: str = "paper") -> list[str]:
    """Resolve every method's config and env config now (one omega included), so an unknown key or a
    bad value fails before any run starts; returns the notes of keys a method never reads."""
    notes = []
    for method, over in overrides.items():
        refuse_flag_keys(over)
        try:
            agent_cfg, _ = method_spec(method).resolve(preset, dict(over), env_overrides, recipe)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{method}: {exc} (use --set METHOD:key=value for a key only some methods have)") from None
        notes.append(override_note(method, agent_cfg, over))
    if env_overrides and not overrides:  # only the rule driver: still check the env keys here
        from hpamoec.experiments.train import resolved_env_config

        resolved_env_config("rule", env_overrides)
    return [n for n in notes if n]

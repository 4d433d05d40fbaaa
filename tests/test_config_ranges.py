"""Every agent config field has a documented valid range, checked at construction.

The property: a config built from values of each field's type, hostile ones included (0, -1,
huge, empty or long tuples), either constructs within its documented ranges or raises a
ValueError whose one-line message names the field; never another exception type.
"""

from __future__ import annotations

import dataclasses
import math
import typing

import pytest

from hpamoec.agents.sb3_config import DQNConfig, PPOConfig, SACConfig
from hpamoec.agents.config import HPAMoECConfig
from hpamoec.agents.rule_based import RuleConfig
from hpamoec.envs.config import resolve_config
from hpamoec.utils.config import field_docs, in_range, ranges

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

CLASSES = (HPAMoECConfig, DQNConfig, SACConfig, PPOConfig, RuleConfig)
NUMERIC = (int, float, tuple[int, ...], tuple[float, ...])

ints = st.one_of(st.sampled_from((0, -1, 1, 2, 2**31, 2**63, 10**20, -(2**63), 10**400)), st.integers(-10**6, 10**6))
floats = st.one_of(st.sampled_from((0.0, -0.0, -1.0, 1.0, 2.0, 1e-300, 1e300, -1e300, float("nan"), float("inf"))),
                   st.floats(-1e3, 1e3))
strings = st.one_of(st.sampled_from(("", "auto", "cpu", "relu", "tanh", "linear", "fused", "random", "sac-h", "dqn",
                                     "auto_0.1", "auto_-1", "1e400")), st.text(max_size=6))


def _within(value, rule: str) -> bool:
    """``value`` in the interval ``rule`` ("[0, 1]", "(0, inf)", "[1, 1e12]"), read here, apart
    from utils.config's parser."""
    lo, hi = (float(t) for t in rule[1:-1].split(","))
    try:
        v = float(value)
    except OverflowError:  # an int beyond float range
        v = math.copysign(math.inf, value)
    return (v >= lo if rule[0] == "[" else v > lo) and (v <= hi if rule[-1] == "]" else v < hi)


def strategy(tp):
    if tp is bool:
        return st.booleans()
    if tp is int:
        return ints
    if tp is float:
        return st.one_of(floats, ints)
    if typing.get_origin(tp) is tuple:
        inner = strategy(typing.get_args(tp)[0])
        return st.one_of(st.lists(inner, max_size=5), st.just([1] * 40)).map(tuple)
    if typing.get_origin(tp) is typing.Literal:
        return st.one_of(st.sampled_from(typing.get_args(tp)), strings)
    return strings


@settings(max_examples=120, deadline=None, derandomize=True, database=None)
@given(st.sampled_from(CLASSES), st.data())
def test_hostile_values_construct_or_name_the_field(cls, data):
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name != "variant"]
    chosen = data.draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True), label="fields")
    kwargs = {n: data.draw(strategy(hints[n]), label=n) for n in chosen}
    try:
        cfg = cls(**kwargs)
    except ValueError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, msg
        assert f"{cls.__name__}." in msg and any(n in msg for n in chosen), (chosen, msg)  # a drawn field's rule
        return
    for name, rule in ranges(cls).items():  # what constructs lies within every documented range
        value = getattr(cfg, name)
        for v in value if isinstance(value, tuple) else () if value is None else (value,):
            assert _within(v, rule), (name, v, rule)


def test_the_cli_help_states_the_shared_fields_ranges(capsys):
    from hpamoec.cli import main

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for name in ("total_timesteps", "seed", "checkpoint_every"):
        assert f"Valid: in {ranges(HPAMoECConfig)[name]}" in out, name


@pytest.mark.parametrize("cls", CLASSES)
def test_every_numeric_field_has_a_documented_range(cls):
    hints, rules, docs = typing.get_type_hints(cls), ranges(cls), field_docs(cls)
    for f in dataclasses.fields(cls):
        if hints[f.name] in NUMERIC:
            assert f.name in rules, f"{cls.__name__}.{f.name} has no documented range"
            assert f"Valid: in {rules[f.name]}." in docs[f.name]  # field_docs states it
            assert in_range(0 if f.default == () else max(f.default) if isinstance(f.default, tuple) else f.default,
                            rules[f.name])


@pytest.mark.parametrize("cls, field, value, rule", [
    (HPAMoECConfig, "epsilon_start", 2.0, "[0, 1]"),
    (HPAMoECConfig, "loss_weights", (-1.0, 0.0, 0.0, 0.0), "[0, 1000]"),
    (HPAMoECConfig, "loss_weights", (0.0, 0.0, 0.0, 0.0), "not all 0"),
    (HPAMoECConfig, "learning_starts", -1, "[0, 1e12]"),
    (HPAMoECConfig, "sigma_threshold", -1.0, "[0, inf)"),
    (HPAMoECConfig, "max_grad_norm", -1.0, "[0, inf)"),
    (HPAMoECConfig, "num_critics", 100_000, "[1, 100]"),
    (HPAMoECConfig, "hidden_sizes", (100_000, 100_000), "[1, 8192]"),
    (HPAMoECConfig, "total_timesteps", 2**64, "[1, 1e12]"),
    (HPAMoECConfig, "critic_lr", 1e30, "(0, 1]"),
    (HPAMoECConfig, "actor_lr", 1.5, "(0, 1]"),
    (DQNConfig, "target_update_interval", 0, "[1, 1e12]"),
    (SACConfig, "ent_coef", "auto_x", "'auto_<init>'"),
])
def test_issue_cases_name_field_and_rule(cls, field, value, rule):
    with pytest.raises(ValueError) as exc:
        cls(**{field: value})
    assert f"{cls.__name__}.{field} = " in str(exc.value) and rule in str(exc.value)


@pytest.mark.parametrize("value", [0, 15, 10**6, 600.5])
def test_render_width_refused_at_resolve(value):
    with pytest.raises(ValueError, match=r"'render.width' .* expected an integer in \[16, 8192\] px"):
        resolve_config({"render": {"width": value}})


@pytest.mark.parametrize("text", ["[64,64.9]", "[64,true]", "[0.5,0.5]"])
def test_a_list_for_an_int_tuple_is_refused_not_truncated(text):
    """--set hidden_sizes=[64,64.9] became (64, 64) and [64,true] (64, 1)."""
    from hpamoec.agents import make_config

    with pytest.raises(ValueError, match=r"config key 'hidden_sizes': cannot read .* as tuple"):
        make_config("hpa-moec", "cpu", {"hidden_sizes": text})
    assert make_config("hpa-moec", "cpu", {"hidden_sizes": "[32, 16]"}).hidden_sizes == (32, 16)
    assert make_config("hpa-moec", "cpu", {"omega": "[1, 0]"}).omega == (1.0, 0.0)  # ints for a float tuple


def test_sb3_step_size_has_an_upper_bound():
    from hpamoec.agents.registry import make_method_config

    for method in ("sac-h", "dqn", "ppo-h"):
        with pytest.raises(ValueError, match=r"learning_rate = 1e\+30: expected a value in \(0, 1\]"):
            make_method_config(method, "cpu", {"learning_rate": 1e30})

"""Property-based fuzzing (hypothesis) of the config and override parsers.

The parsers: ``--set`` / ``--env-set`` key=value lists (utils/config.py), ``replace_checked`` on
every agent config and SimConfig (what ``--set`` and ``SimConfig.from_dict`` go through), the
agent configs' ``from_dict`` (what a checkpoint's stored config goes through), ``resolve_config``
of the env, ``MethodSpec.resolve`` (everything ``hpamoec train`` checks before writing), a run's
config.json, and the sweep's ``--seeds`` / ``--methods`` / ``--set METHOD:k=v``.

Every outcome must be a value or a ``ValueError`` whose message is one line naming the key (or
the file); no other exception, and each example within the hypothesis deadline (no hang, e.g.
on deeply nested JSON or a 5000-digit number).
"""

from __future__ import annotations

import dataclasses
import json
import typing

import pytest

from hpamoec.agents.sb3_config import SB3Config, sb3_config_class, sb3_config_from_dict
from hpamoec.agents.config import HPAMoECConfig, config_from_dict
from hpamoec.agents.methods import method_spec
from hpamoec.agents.rule_based import RuleConfig
from hpamoec.envs.config import ENV_RANGES, default_config, resolve_config
from hpamoec.experiments.flags import parse_method_overrides, parse_methods, parse_seeds
from hpamoec.sim.config import SimConfig
from hpamoec.utils.config import check_types, parse_env_overrides, parse_overrides, replace_checked
from hpamoec.utils.runlog import read_run_config

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FUZZ = settings(max_examples=150, deadline=3000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# strings a user (or a damaged file) may give: numbers in every spelling, JSON, separators, junk
NASTY = ("", " ", "nan", "-nan", "inf", "-inf", "1e400", "-1e400", "1e-400", "0", "-0", "-1", "1.5", "1e3", "0x10",
         "9" * 5000, "true", "False", "none", "null", "[]", "[1, 2]", "[1,", "{}", '{"a": 1}', "[" * 3000 + "]" * 3000,
         "1,2,3", ",", ",,", "a,b", "[\"a\"]", "=", "==", "é", "\x00", "\n", "64,64", "[64, 64]", "0.4,0.6", "[0.4,0.6]")
texts = st.one_of(st.sampled_from(NASTY), st.text(max_size=12),
                  st.integers(-2**70, 2**70).map(str), st.floats().map(repr))
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)

AGENT_CLASSES = (HPAMoECConfig, sb3_config_class("dqn"), sb3_config_class("sac-h"), sb3_config_class("ppo-h"),
                 RuleConfig, SimConfig)


def assert_one_line(exc: BaseException, *any_of: str) -> None:
    msg = str(exc)
    assert type(exc) is ValueError or isinstance(exc, ValueError), repr(exc)
    assert msg and "\n" not in msg, repr(msg)
    if any_of:
        assert any(n in msg for n in any_of), (any_of, msg)


def field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


# ---------------------------------------------------------------------------------------------
# --set and --env-set
# ---------------------------------------------------------------------------------------------
@FUZZ
@given(st.lists(st.one_of(texts, st.tuples(texts, texts).map("=".join)), max_size=4))
def test_parse_overrides(items):
    try:
        out = parse_overrides(items)
    except ValueError as exc:
        assert_one_line(exc, "override", "--set")
        return
    assert all(isinstance(k, str) and k for k in out)


dotted = st.lists(st.one_of(st.sampled_from(("action", "acc_max", "reward", "weights", "sim", "duration", "")),
                            st.text(max_size=5)), min_size=1, max_size=3).map(".".join)


@FUZZ
@given(st.lists(st.one_of(texts, st.tuples(dotted, texts).map("=".join)), max_size=4))
def test_parse_env_overrides(items):
    try:
        out = parse_env_overrides(items)
    except ValueError as exc:
        assert_one_line(exc, "--env-set")
        return
    assert isinstance(out, dict)
    json.dumps(out)  # what config.json stores


@FUZZ
@given(st.sampled_from(AGENT_CLASSES), st.data())
def test_set_on_every_config_names_the_key(cls, data):
    """``--set KEY=VALUE`` (strings) on each agent config and SimConfig: a config with every field
    of its declared type, or a one-line error naming the key."""
    key = data.draw(st.one_of(st.sampled_from(field_names(cls)), st.text(max_size=8)), label="key")
    value = data.draw(texts, label="value")
    base = cls(variant="sac-h") if cls is sb3_config_class("sac-h") else cls()
    try:
        cfg = replace_checked(base, {key: value})
    except ValueError as exc:
        # the key itself, or the field a cross-field rule names (SimConfig: lane_capacity -> road_length)
        assert_one_line(exc, key if key.isprintable() and key else repr(key),
                        *(f"{cls.__name__}.{f}" for f in field_names(cls)))
        return
    check_types(cfg)  # the accepted value has the field's type


@FUZZ
@given(st.sampled_from(AGENT_CLASSES), st.data())
def test_typed_values_on_every_config(cls, data):
    """Values of any JSON type (a config.json or a checkpoint): accepted with the declared type or
    a one-line error naming the key."""
    key = data.draw(st.sampled_from(field_names(cls)), label="key")
    value = data.draw(json_values, label="value")
    base = cls(variant="sac-h") if cls is sb3_config_class("sac-h") else cls()
    try:
        cfg = replace_checked(base, {key: value})
    except ValueError as exc:
        assert_one_line(exc)
        assert key in str(exc) or any(f in str(exc) for f in field_names(cls)), str(exc)
        return
    check_types(cfg)


# ---------------------------------------------------------------------------------------------
# from_dict: what a checkpoint's stored agent config goes through
# ---------------------------------------------------------------------------------------------
def _mutated(d: dict, data) -> object:
    kind = data.draw(st.sampled_from(("replace", "add", "drop", "whole")), label="kind")
    d = json.loads(json.dumps(d))
    if kind == "whole":
        return data.draw(json_values, label="whole")
    key = data.draw(st.sampled_from(sorted(d)), label="key")
    if kind == "replace":
        d[key] = data.draw(json_values, label="value")
    elif kind == "add":
        d[data.draw(st.text(max_size=8), label="new key")] = data.draw(json_values, label="value")
    else:
        del d[key]
    return d


@FUZZ
@given(st.data())
def test_hpamoec_config_from_dict(data):
    d = _mutated(dataclasses.asdict(HPAMoECConfig()), data)
    try:
        cfg = config_from_dict(d)
    except ValueError as exc:
        assert_one_line(exc)
        return
    check_types(cfg)


@FUZZ
@given(st.sampled_from(("dqn", "sac-c", "sac-h", "ppo-h")), st.data())
def test_sb3_config_from_dict(method, data):
    d = _mutated(dataclasses.asdict(sb3_config_class(method)(variant=method)), data)
    try:
        cfg = sb3_config_from_dict(d)
    except ValueError as exc:
        assert_one_line(exc)
        return
    assert isinstance(cfg, SB3Config)
    check_types(cfg)


# ---------------------------------------------------------------------------------------------
# the env config and what `hpamoec train` resolves before writing anything
# ---------------------------------------------------------------------------------------------
def _env_paths(cfg: dict, prefix: tuple = ()) -> list[tuple]:
    out = []
    for k, v in cfg.items():
        out.append(prefix + (k,))
        if isinstance(v, dict) and k != "sim":
            out.extend(_env_paths(v, prefix + (k,)))
    return out


ENV_PATHS = _env_paths(default_config()) + [("sim", f) for f in field_names(SimConfig)]


@st.composite
def env_overrides(draw):
    over: dict = {}
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(ENV_PATHS))
        node = over
        for p in path[:-1]:
            node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else node
        node[path[-1]] = draw(st.one_of(json_values, texts))
    return over


@FUZZ
@given(env_overrides())
def test_resolve_config_names_the_key(over):
    try:
        cfg = resolve_config(over)
    except ValueError as exc:
        assert_one_line(exc, "config key", "preset")
        return
    try:  # the simulator's own keys are checked by SimConfig (the env builds it)
        SimConfig.from_dict(cfg["sim"])
    except ValueError as exc:
        assert_one_line(exc, "config key", "SimConfig")


def _within(value, rule: str) -> bool:
    """``value`` in the interval ``rule`` ("(0, 10]", "(0, inf)"), read here, apart from utils.config."""
    lo, hi = (float(t) for t in rule[1:-1].split(","))
    v = float(value)
    return (v >= lo if rule[0] == "[" else v > lo) and (v <= hi if rule[-1] == "]" else v < hi)


# numbers a user may type for a numeric env key: the bounds, just past them, huge, negative
env_numbers = st.one_of(st.sampled_from((0, 0.0, -0.0, -5, 1e-300, 0.5, 1, 3.5, 9.99, 10, 10.0001, 18, 99.9, 100,
                                         100.5, 1e9, 1e30, -1e30, 1.5707963267948966, 1.5707963267948968)),
                        st.floats(-200, 200), st.integers(-10**6, 10**6))


@st.composite
def ranged_env_overrides(draw):
    """1-3 keys of envs/config.py ENV_RANGES, each a number (a list of them for a list key)."""
    over: dict = {}
    for key in draw(st.lists(st.sampled_from(sorted(ENV_RANGES)), min_size=1, max_size=3, unique=True)):
        section, _, name = key.rpartition(".")
        node = over.setdefault(section, {}) if section else over
        list_key = isinstance(default_config()[section][name] if section else default_config()[name], (tuple, list))
        node[name] = draw(st.lists(env_numbers, max_size=5)) if list_key else draw(env_numbers)
    return over


@FUZZ
@given(ranged_env_overrides())
def test_resolved_env_keys_lie_within_their_ranges(over):
    """The property of tests/test_config_ranges.py for the env: an env config either resolves with
    every numeric key within its documented range (ENV_RANGES; lane_width (0, 10] m, speed_limit
    (0, 100] m/s, each target speed in [0, 100] m/s and increasing) or is a one-line error naming
    a key it was given."""
    try:
        cfg = resolve_config(over)
    except ValueError as exc:
        given_keys = [f"{k}.{n}" for k, v in over.items() if isinstance(v, dict) for n in v] + list(over)
        assert_one_line(exc, *(f"'{k}'" for k in given_keys), "'policy_frequency'", "'reward.low_speed'")
        return
    for key, (rule, _) in ENV_RANGES.items():
        section, _, name = key.rpartition(".")
        value = (cfg[section] if section else cfg)[name]
        for v in value if isinstance(value, tuple) else () if value is None else (value,):
            assert _within(v, rule), (key, v, rule)
    speeds = cfg["action"]["target_speeds"]
    assert len(speeds) >= 2 and all(b > a for a, b in zip(speeds, speeds[1:]))


@pytest.mark.parametrize("over, needle", [
    ({"lane_width": 1e9}, "'lane_width' = 1000000000.0 is invalid: expected in (0, 10] m"),
    ({"speed_limit": 1e30}, "'speed_limit' = 1e+30 is invalid: expected in (0, 100] m/s"),
    ({"action": {"target_speeds": [-5, 5]}}, "'action.target_speeds' = [-5, 5] is invalid: expected in [0, 100] m/s"),
    ({"action": {"target_speeds": [0, 150]}}, "'action.target_speeds' = [0, 150] is invalid"),
])
def test_issue_env_values_are_refused_naming_key_and_rule(over, needle):
    with pytest.raises(ValueError) as exc:
        resolve_config(over)
    assert_one_line(exc.value, needle)
    resolve_config({"lane_width": 10, "speed_limit": 100, "action": {"target_speeds": [0, 100]}})  # the bounds


@FUZZ
@given(st.sampled_from(("hpa-moec", "da-mo", "sac-h", "dqn", "rule")), st.data())
def test_method_resolve(method, data):
    """``MethodSpec.resolve``: what `hpamoec train` checks before touching the run folder."""
    spec = method_spec(method)
    keys = st.one_of(st.sampled_from(field_names(spec.config_class)), st.text(max_size=6))
    over = data.draw(st.dictionaries(keys, texts, max_size=2), label="--set")
    env_over = data.draw(st.one_of(st.just({}), env_overrides()), label="--env-set")
    preset = data.draw(st.sampled_from(spec.presets + ("nope",)), label="preset")
    try:
        spec.resolve(preset, over, env_over)
    except ValueError as exc:
        assert_one_line(exc)


# ---------------------------------------------------------------------------------------------
# files: a run's config.json
# ---------------------------------------------------------------------------------------------
@FUZZ
@given(st.one_of(st.binary(max_size=64), json_values.map(lambda v: json.dumps(v).encode()),
                 st.sampled_from((b"", b"{", b'{"train": {"steps": 1}', b"[" * 5000, b"\xff\xfe"))),
       st.sampled_from(((), ("train.steps",), ("method", "env_config"))))
def test_read_run_config(tmp_path_factory, content, required):
    path = tmp_path_factory.mktemp("cfg") / "config.json"
    path.write_bytes(content)
    try:
        out = read_run_config(path, required=required)
    except ValueError as exc:
        assert_one_line(exc, str(path))
        return
    assert isinstance(out, dict)
    for key in required:
        node = out
        for part in key.split("."):
            node = node[part]


# ---------------------------------------------------------------------------------------------
# the sweep's own parsers
# ---------------------------------------------------------------------------------------------
@FUZZ
@given(texts, st.one_of(texts, st.sampled_from(("all", "hpa-moec,rule", "dqn, sac-h", "rule,nope"))),
       st.lists(st.one_of(texts, st.tuples(st.sampled_from(("", "hpa-moec:", "dqn:", "nope:", "rule:")),
                                           texts, texts).map(lambda t: f"{t[0]}{t[1]}={t[2]}")), max_size=3))
def test_sweep_parsers(seeds, methods, sets):
    for parse in (lambda: parse_seeds(seeds), lambda: parse_methods(methods)):
        try:
            parse()
        except ValueError as exc:
            assert_one_line(exc)
    try:
        parse_method_overrides(sets, ["hpa-moec", "dqn", "rule"])
    except ValueError as exc:
        assert_one_line(exc, "--set", "method")


_NO_RULE = typing.TypeVar("_NO_RULE")  # a field type check_types has no rule for


def test_check_types_knows_every_field_type():
    """Every field of every config has a type the checker understands (its default passes; a type
    without a rule raises TypeError, tested with one)."""
    for cls in AGENT_CLASSES:
        hints = typing.get_type_hints(cls)
        assert set(hints) >= set(field_names(cls))
        check_types(cls(variant="sac-h") if cls is sb3_config_class("sac-h") else cls())

    @dataclasses.dataclass
    class Odd:
        x: _NO_RULE = 0

    with pytest.raises(TypeError, match="no rule for the field type"):
        check_types(Odd())


@pytest.mark.parametrize("parse, item, flag", [
    (parse_env_overrides, 'lanes_count="3"', "--env-set lanes_count"),
    (parse_env_overrides, 'sim.lane_speed_limit="30"', "--env-set sim.lane_speed_limit"),
    (parse_env_overrides, 'duration=" 1e3 "', "--env-set duration"),
    (parse_overrides, 'batch_size="8"', "--set batch_size"),
    (lambda items: parse_method_overrides(items, ["hpa-moec"]), 'hpa-moec:gamma="0.9"', "--set gamma"),
])
def test_a_number_in_json_quotes_is_refused_by_the_parsers(parse, item, flag):
    """lanes_count='"3"' is a JSON string where an int is meant: sim.lane_speed_limit="30" was stored
    as the string '30' and read by SimConfig as 30.0. A quoted word stays a string as meant."""
    with pytest.raises(ValueError) as exc:
        parse([item])
    assert_one_line(exc.value, f"{flag}=", "a quoted (JSON) string where a number is meant; write the number unquoted")
    assert parse_env_overrides(['preset="paper"', "lanes_count=3"]) == {"preset": "paper", "lanes_count": 3}
    assert parse_overrides(['device="cpu"']) == {"device": '"cpu"'}

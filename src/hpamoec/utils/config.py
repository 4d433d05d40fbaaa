"""Frozen-dataclass configs: overrides from dicts / ``key=value`` strings with clear errors."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import typing
from typing import Any, Mapping, TypeVar

import numpy as np

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """The one-line doc of each dataclass field (``metadata["doc"]``), ending with its valid range
    (:func:`ranges`) where it has one: the CLI's help states what :func:`check_ranges` enforces."""
    rules = ranges(cls)
    out = {}
    for f in dataclasses.fields(cls):
        text = f.metadata.get("doc", "")
        if f.name in rules:
            text = f"{text.rstrip('.')}. Valid: {describe_range(rules[f.name])}."
        out[f.name] = text
    return out


# ---------------------------------------------------------------------------------------------
# documented ranges: a config class declares ``RANGES: ClassVar[dict[str, str]] = {"gamma": "[0, 1]"}``
# (interval notation, "inf" allowed; a tuple field's rule applies to each element) and calls
# ``check_ranges(self)`` after ``check_types(self)`` in ``__post_init__``.
# ---------------------------------------------------------------------------------------------
_INTERVAL = re.compile(r"^([\[(])\s*([-+]?[\w.]+)\s*,\s*([-+]?[\w.]+)\s*([\])])$")


def ranges(cls: type) -> dict[str, str]:
    """Field -> interval rule of a config class, its bases' first (a subclass may narrow a rule)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        out.update(vars(klass).get("RANGES", {}))
    return out


def _interval(rule: str) -> tuple[float, float, bool, bool]:
    m = _INTERVAL.match(rule)
    if m is None:
        raise TypeError(f"range rule {rule!r} is not an interval such as '[0, 1]' or '(0, inf)'")
    return float(m.group(2)), float(m.group(3)), m.group(1) == "[", m.group(4) == "]"


def in_range(value: Any, rule: str) -> bool:
    """Whether the number ``value`` lies in the interval ``rule`` (e.g. ``"(0, 1]"``)."""
    lo, hi, lo_closed, hi_closed = _interval(rule)
    v = value if isinstance(value, int) else float(value)  # a Python int compares exactly, however large
    return (v >= lo if lo_closed else v > lo) and (v <= hi if hi_closed else v < hi)


def describe_range(rule: str) -> str:
    return f"in {rule}"


def check_ranges(cfg: Any) -> None:
    """Refuse a field outside its class's documented range (:func:`ranges`): ValueError naming the
    field, the value and the rule, on one line. Call it after :func:`check_types`."""
    for name, rule in ranges(type(cfg)).items():
        value = getattr(cfg, name)
        values = value if isinstance(value, (tuple, list)) else () if value is None else (value,)
        bad = [v for v in values if not in_range(v, rule)]
        if bad:
            each = " (each element)" if isinstance(value, (tuple, list)) else ""
            raise ValueError(f"{type(cfg).__name__}.{name} = {_short(value)}: expected a value {describe_range(rule)}"
                             f"{each}")


def doc(text: str, default: Any = dataclasses.MISSING, **kwargs: Any) -> Any:
    """A dataclass field with a one-line doc: ``x: float = doc("Step size (paper: 0.01).", 0.01)``."""
    if default is not dataclasses.MISSING and isinstance(default, (list, dict, set)):
        raise TypeError("use a tuple (immutable) default for a frozen config field")
    return dataclasses.field(default=default, metadata={"doc": text}, **kwargs)


def _coerce(value: Any, tp: Any, name: str) -> Any:
    """Turn a string from the command line into the field's type."""
    if not isinstance(value, str):
        return value
    origin = typing.get_origin(tp)
    if tp is bool:
        low = value.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"config key {name!r}: expected a boolean, got {value!r}")
    if tp is int:
        return int(value.strip())
    if tp is float:
        return float(value.strip())
    if tp is str:
        return value
    if origin is tuple or tp is tuple:
        parsed = json.loads(value) if value.strip().startswith("[") else [v for v in value.split(",") if v]
        args = typing.get_args(tp)
        inner = args[0] if args else float
        # each element as its own text, so [64, 64.9] or [64, true] for an int tuple is refused, not truncated
        return tuple(_coerce(v if isinstance(v, str) else json.dumps(v), inner, name) for v in parsed)
    if origin is typing.Union or str(origin) == "types.UnionType":
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value.lower() in ("none", "null"):
            return None
        return _coerce(value, args[0], name) if args else value
    if typing.get_origin(tp) is typing.Literal:
        return value
    return value


def replace_checked(cfg: T, overrides: Mapping[str, Any] | None = None) -> T:
    """``dataclasses.replace`` that refuses unknown keys and coerces strings to the field types.

    Raises ``ValueError`` naming the unknown key and listing the allowed ones.
    """
    if not overrides:
        return cfg
    hints = typing.get_type_hints(type(cfg))
    names = {f.name for f in dataclasses.fields(cfg)}
    changes = {}
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(
                f"unknown config key {key!r} for {type(cfg).__name__}; allowed keys: {sorted(names)}"
            )
        try:
            changes[key] = _coerce(value, hints[key], key)
        except (TypeError, ValueError, RecursionError, OverflowError) as exc:
            raise ValueError(f"config key {key!r}: cannot read {_short(value)} as {_type_name(hints[key])}: "
                             f"{_short(str(exc), 120, quote=False)}") from None
    return dataclasses.replace(cfg, **changes)


def _short(value: Any, limit: int = 80, quote: bool = True) -> str:
    """``repr(value)`` (or ``str`` with ``quote=False``) cut to ``limit`` characters, on one line."""
    text = repr(value) if quote else str(value)
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _type_ok(value: Any, tp: Any) -> bool:
    """Whether ``value`` is of the field type ``tp`` (int, float, bool, str, tuple[...], Optional, Literal)."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return True
    if tp is bool:
        return isinstance(value, (bool, np.bool_))
    if tp is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if tp is float:
        if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, (bool, np.bool_)):
            return False
        try:
            return math.isfinite(float(value))
        except OverflowError:  # an int beyond any float (10**400 in a config.json): not a finite float
            return False
    if tp is str:
        return isinstance(value, str)
    if origin is tuple or tp is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (tuple, list)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_type_ok(v, args[0]) for v in value)
        if args:
            return len(args) == len(value) and all(_type_ok(v, a) for v, a in zip(value, args))
        return True
    if origin is typing.Union or str(origin) == "types.UnionType":
        return any(_type_ok(value, a) if a is not type(None) else value is None for a in typing.get_args(tp))
    if origin is typing.Literal:
        return value in typing.get_args(tp)
    if origin is not None and isinstance(origin, type):
        return isinstance(value, origin)
    if isinstance(tp, type):
        return isinstance(value, tp)
    raise TypeError(f"check_types has no rule for the field type {tp!r}; add one to utils/config.py _type_ok")


def check_types(cfg: Any) -> None:
    """Refuse a dataclass config whose fields do not have their declared types (ValueError naming
    the field and the type); call it first in ``__post_init__`` so the range checks compare numbers.
    Floats must be finite; ints are accepted where a float is declared."""
    hints = typing.get_type_hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if not _type_ok(value, hints[f.name]):
            raise ValueError(f"{type(cfg).__name__}.{f.name} = {_short(value)}: expected {_type_name(hints[f.name])}"
                             + (" (finite)" if "float" in _type_name(hints[f.name]) else ""))


def config_from_mapping(cls: type[T], d: Any, what: str = "") -> T:
    """``cls(**d)`` for a dict from a JSON file or a checkpoint: ValueError (naming ``what``) for a
    non-dict, unknown keys or bad values; lists become tuples."""
    where = f"{what}: " if what else ""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}{cls.__name__} must be a JSON object / dict, got {type(d).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(str(k) for k in set(d) - names)
    if unknown:
        raise ValueError(f"{where}unknown {cls.__name__} keys {unknown}")
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}{_short(str(exc), 300, quote=False)}") from None


def require_at_least(flag: str, value: Any, minimum: int = 1, maximum: int | None = None) -> None:
    """The one-line refusal of a count or size below its minimum (or above ``maximum``), naming
    the flag or key."""
    if value < minimum:
        raise ValueError(f"{flag} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{flag} must be <= {maximum}, got {_short(value)}")


def _key_value(item: str, what: str, hint: str = "") -> tuple[str, str]:
    """``"key=value"`` -> ``("key", "value")``; a ValueError naming ``what`` and the rule otherwise."""
    if "=" not in item:
        raise ValueError(f"{what} {_short(item)} must look like key=value{hint}")
    key, value = item.split("=", 1)
    if not key.strip():
        raise ValueError(f"{what} {_short(item)}: empty key (expected key=value{hint})")
    return key.strip(), value.strip()


def refuse_quoted_number(flag: str, key: str, text: str) -> None:
    """A value in JSON quotes whose text is a number (``lanes_count='"3"'``): a string where a
    number is meant, which a reader that converts strings would store as the number 3. Refused in
    one line; a quoted word (``preset='"paper"'``) is a string as meant and passes."""
    t = text.strip()
    if len(t) < 2 or t[0] != '"' or t[-1] != '"':
        return
    try:
        inner = json.loads(t)
        number = json.loads(inner.strip()) if isinstance(inner, str) else None
    except (json.JSONDecodeError, RecursionError):
        return
    if isinstance(number, (int, float)) and not isinstance(number, bool):
        raise ValueError(f"{flag} {key}={_short(t)}: a quoted (JSON) string where a number is meant; "
                         f"write the number unquoted ({key}={inner.strip()})")


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}`` (from ``--set`` on the command line); a key
    given twice is refused (the later one would silently win), and so is a number in JSON quotes
    (:func:`refuse_quoted_number`)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, value = _key_value(item, "override")
        refuse_quoted_number("--set", key, value)
        if key in out:
            raise ValueError(f"--set {key} is given twice ({_short(out[key])!s}, then {_short(value)!s}); give it once")
        out[key] = value
    return out


def _parse_value(text: str) -> Any:
    """A command-line value: JSON when it parses (numbers, true/false, null, [lists], {dicts}),
    else the plain string; Python spellings True/False/None are accepted."""
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return json.loads(t)
    except RecursionError:
        raise ValueError(f"value {_short(t)} is nested too deeply") from None
    except json.JSONDecodeError:
        if "," in t and not t.startswith(("[", "{")):
            parts = [p.strip() for p in t.split(",") if p.strip()]
            try:
                return [json.loads(p) for p in parts]
            except (json.JSONDecodeError, RecursionError):
                return parts
        return t


def parse_env_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["action.acc_max=2", "duration=60"]`` -> ``{"action": {"acc_max": 2}, "duration": 60}``;
    a number in JSON quotes (``lanes_count='"3"'``) is refused (:func:`refuse_quoted_number`)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, value = _key_value(item, "--env-set", " (dotted key, e.g. action.acc_max=2)")
        refuse_quoted_number("--env-set", key, value)
        parts = [p.strip() for p in key.split(".")]
        try:
            parsed = _parse_value(value)
        except ValueError as exc:
            raise ValueError(f"--env-set {key}: {exc}") from None
        if not all(parts):
            raise ValueError(f"--env-set {item!r}: empty part in the dotted key {key!r}")
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"--env-set {item!r}: {p!r} was already set to a value, not a section")
            node = nxt
        if isinstance(node.get(parts[-1]), dict):
            raise ValueError(f"--env-set {_short(item)}: {key!r} is a section set by another --env-set; give its keys")
        if parts[-1] in node:
            raise ValueError(f"--env-set {key} is given twice; give it once (the later one would silently win)")
        node[parts[-1]] = parsed
    return out


def merge_env_overrides(base: Mapping[str, Any] | None, over: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge ``over`` into a copy of ``base`` (the env validates the keys)."""
    out = json.loads(json.dumps(dict(base or {}), default=list))
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_env_overrides(out[k], v)
        else:
            out[k] = v
    return out


def to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-friendly dict of a (possibly nested) dataclass config."""
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))

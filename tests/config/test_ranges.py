"""Every number of the configuration tree has a range, every string enum is a ``Literal``, and
one validator refuses a value outside either, naming the full key, before any work starts."""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterator
from typing import Any

import pytest

from r2f.checks import RANGE, Checked, FieldError, Range, _hints, _literal_choices, check_tree, ranged
from r2f.config import DERIVED, PRESETS, ConfigError, compose, preset

# Free-form strings: names looked up in a registry or read with former names (checked by their
# class), texts, paths, prompts. Every other string field must be a Literal.
FREE_STRINGS = {
    "preset", "agent.policy", "agent.planning", "agent.encoder.name", "agent.encoder.weights",
    "agent.encoder.device", "agent.world.room_classifier.prompt", "run.episodes", "run.scenes_dir",
}  # fmt: skip
FREE_STRING_SUFFIXES = ("_path", "_dir", "table", "footprint_priors", "text", "prompt", "device")


def _leaves(obj: Any, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field[Any], Any, Any]]:
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            yield from _leaves(v, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f, v, hints[f.name]


def _is_numeric(tp: Any) -> bool:
    args = typing.get_args(tp) or (tp,)
    numbers = {int, float}
    return any(a in numbers for a in args) or (
        typing.get_origin(tp) is tuple and any(a in numbers for a in typing.get_args(tp))
    )


LEAVES = {key: (f, v, tp) for name in PRESETS for key, f, v, tp in _leaves(preset(name))}
RANGED = sorted(k for k, (f, _, _) in LEAVES.items() if RANGE in f.metadata and k not in DERIVED)


def test_every_number_has_a_range_and_every_enum_is_a_literal() -> None:
    unranged = sorted(
        k
        for k, (f, _, tp) in LEAVES.items()
        if _is_numeric(tp) and RANGE not in f.metadata
    )
    assert not unranged, f"numeric fields without ranged(...): {unranged}"
    plain = sorted(
        k
        for k, (_, v, tp) in LEAVES.items()
        if tp is str or tp == (str | None)
        if k not in FREE_STRINGS and not k.endswith(FREE_STRING_SUFFIXES)
    )
    assert not plain, f"string fields that are neither Literal nor free text: {plain}"


def test_every_preset_passes_the_validator() -> None:
    for name in PRESETS:
        check_tree(preset(name))


def _outside(rng: Range, is_int: bool) -> Any:
    """A value just outside ``rng``."""
    if rng.lo is not None:
        v = rng.lo if rng.lo_open else rng.lo - (1 if is_int else 1e-3 * max(1.0, abs(rng.lo)))
    else:
        assert rng.hi is not None
        v = rng.hi if rng.hi_open else rng.hi + (1 if is_int else 1e-3 * max(1.0, abs(rng.hi)))
    return int(v) if is_int else float(v)


@pytest.mark.parametrize("key", RANGED)
def test_a_value_outside_the_range_is_refused_naming_the_key(key: str) -> None:
    f, value, tp = LEAVES[key]
    rng: Range = f.metadata[RANGE]
    is_int = int in (typing.get_args(tp) or (tp,)) and float not in (typing.get_args(tp) or (tp,))
    if isinstance(value, tuple):
        bad = "[" + ",".join(str(_outside(rng, isinstance(x, int))) for x in value) + "]"
    else:
        bad = str(_outside(rng, is_int))
    with pytest.raises(ConfigError, match=rf"^--set: {key} must be"):
        compose("ours", overrides=[f"{key}={bad}"])
    if not is_int and not isinstance(value, tuple):
        with pytest.raises(ConfigError, match=rf"^--set: {key} must be a number"):
            compose("ours", overrides=[f"{key}=nan"])


def test_derived_values_are_checked_through_their_source() -> None:
    for target, source in DERIVED.items():
        f = LEAVES[source][0]
        if RANGE in f.metadata:
            with pytest.raises(ConfigError, match=rf"^--set: {source} must be"):
                compose("ours", overrides=[f"{source}=-1"])
            assert RANGE in LEAVES[target][0].metadata, target


def test_literal_enums_are_refused_naming_the_choices() -> None:
    enums = sorted(k for k, (_, v, tp) in LEAVES.items() if _literal_choices(tp) is not None)
    assert len(enums) >= 10
    for key in enums:
        with pytest.raises(ConfigError, match=key.rsplit(".", 1)[-1]):
            compose("ours", overrides=[f"{key}=not-a-choice"])


def test_short_options_are_checked_too() -> None:
    with pytest.raises(ConfigError, match=r"agent\.seed must be in \[0, 4294967295\], got -1"):
        compose("ours", shortcuts={"seed": -1})
    with pytest.raises(ConfigError, match=r"run\.max_steps must be in \[1, "):
        compose("ours", shortcuts={"max_steps": 0})


@dataclasses.dataclass
class _Demo(Checked):
    length: float = ranged(1.0, gt=0.0)
    fraction: float = ranged(0.5, ge=0.0, le=1.0)
    count: int = ranged(1, ge=1)
    limit: float = ranged(math.inf, gt=0.0, inf=True)
    mode: typing.Literal["a", "b"] = "a"
    optional: float | None = ranged(None, ge=0.0)
    free: float = 0.0

    def check(self) -> None:
        if self.count > 10 and self.fraction > 0.9:
            raise ValueError("count > 10 needs fraction <= 0.9")


def test_the_validator_on_a_class_built_by_hand() -> None:
    _Demo()
    _Demo(optional=None, limit=math.inf)
    cases = [
        ({"length": 0.0}, "_Demo.length must be > 0, got 0.0"),
        ({"fraction": 1.5}, r"_Demo.fraction must be in \[0, 1\], got 1.5"),
        ({"count": 0}, "_Demo.count must be >= 1, got 0"),
        ({"mode": "c"}, "_Demo.mode: 'c' is not one of 'a', 'b'"),
        ({"optional": -1.0}, "_Demo.optional must be >= 0"),
        ({"free": math.nan}, "_Demo.free must be a number, got nan"),
        ({"free": math.inf}, "_Demo.free must be a finite number, got inf"),
        ({"length": math.inf}, "_Demo.length must be a finite number > 0"),
        ({"count": 11, "fraction": 1.0}, "count > 10 needs fraction"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            _Demo(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(FieldError) as e:
        check_tree(_bad_after_build(), "top.")
    assert e.value.key == "top.count"


def _bad_after_build() -> _Demo:
    d = _Demo()
    d.count = -2  # set after construction, as the short options are
    return d

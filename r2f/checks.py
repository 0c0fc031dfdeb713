"""Ranges on configuration fields, and the one validator that reads them.

A numeric field declares its range where it is defined (``voxel_size: float = ranged(0.1,
gt=0.0)``), and a string enum is typed ``Literal[...]``. :func:`check_fields` reads both (and refuses
NaN, and infinity unless the range allows it, for every float); :func:`check_tree` applies it
to a whole configuration tree and names the dotted key of a bad value. Dataclasses that derive
from :class:`Checked` run the check when they are built; checks between fields of one class go
in its :meth:`Checked.check`.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cache
from typing import Any, Literal

__all__ = ["RANGE", "Checked", "FieldError", "Range", "check_fields", "check_tree", "deferred", "ranged"]

RANGE = "range"
"""The metadata key of a field's :class:`Range`."""


class FieldError(ValueError):
    """A field holds a value outside its range or enum; ``key`` is its (dotted) name."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key} {problem}" if problem.startswith("must") else f"{key}: {problem}")
        self.key = key
        self.problem = problem


@dataclass(frozen=True)
class Range:
    """Closed or open bounds of a number; ``inf`` allows +-infinity (meaning "no limit")."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    inf: bool = False

    def __contains__(self, v: float) -> bool:
        if self.lo is not None and not (v > self.lo if self.lo_open else v >= self.lo):
            return False
        return self.hi is None or (v < self.hi if self.hi_open else v <= self.hi)

    def describe(self) -> str:
        """``"> 0"``, ``">= 1"``, ``"in [0, 1]"``, ``"in (0, 1]"``..."""
        lo, hi = _fmt(self.lo), _fmt(self.hi)
        if self.lo is not None and self.hi is not None:
            return f"in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {hi}"
        return "any number"


def _fmt(v: float | None) -> str:
    return "" if v is None else str(v) if isinstance(v, int) else f"{v:g}"


def ranged(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    inf: bool = False,
) -> Any:
    """A dataclass field with ``default`` and a range (``ge``/``gt`` below, ``le``/``lt`` above;
    ``inf`` allows infinity)."""
    if (ge is not None and gt is not None) or (le is not None and lt is not None):
        raise TypeError("give one lower and one upper bound at most")
    lo, hi = (gt if gt is not None else ge), (lt if lt is not None else le)
    rng = Range(lo, hi, lo_open=gt is not None, hi_open=lt is not None, inf=inf)
    return field(default=default, metadata={RANGE: rng})


_DEFERRED: contextvars.ContextVar[bool] = contextvars.ContextVar("r2f_checks_deferred", default=False)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Build :class:`Checked` dataclasses without checking them (the caller runs
    :func:`check_tree` afterwards, which names each value by its full key)."""
    token = _DEFERRED.set(True)
    try:
        yield
    finally:
        _DEFERRED.reset(token)


class Checked:
    """Mixin of configuration dataclasses: the fields are checked when an instance is built."""

    def __post_init__(self) -> None:
        if not _DEFERRED.get():
            check_fields(self, f"{type(self).__name__}.")
            self.check()

    def check(self) -> None:
        """Checks between fields (raise ``ValueError`` naming them); none by default."""


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _literal_choices(tp: Any) -> tuple[Any, ...] | None:
    """The choices of ``Literal[...]`` (or ``Literal[...] | None``), else None."""
    if typing.get_origin(tp) is Literal:
        return typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if typing.get_origin(arg) is Literal:
                return typing.get_args(arg)
    return None


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def check_fields(obj: Any, prefix: str = "") -> None:
    """Check every field of the dataclass ``obj`` (not its children) against its range or
    enum; raises :class:`FieldError` naming ``prefix`` + the field."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        choices = _literal_choices(hints.get(f.name))
        if choices is not None and v is not None and v not in choices:
            raise FieldError(key, f"{v!r} is not one of {', '.join(map(repr, choices))}")
        rng: Range | None = f.metadata.get(RANGE)
        values = v if isinstance(v, tuple | list) and rng is not None else (v,)
        want = "" if rng is None else " " + rng.describe()
        for x in values:
            if not _is_number(x):
                continue
            if isinstance(x, float) and math.isnan(x):
                raise FieldError(key, f"must be a number{want}, got nan")
            if isinstance(x, float) and math.isinf(x) and not (rng is not None and rng.inf):
                raise FieldError(key, f"must be a finite number{want}, got {x}")
            if rng is not None and not math.isinf(x) and x not in rng:
                raise FieldError(key, f"must be{want}, got {x!r}")


def check_tree(obj: Any, prefix: str = "") -> None:
    """:func:`check_fields` and :meth:`Checked.check` over the dataclass tree ``obj``, each
    bad value named by its dotted key below ``prefix``."""
    check_fields(obj, prefix)
    for f in dataclasses.fields(obj):
        child = getattr(obj, f.name)
        if dataclasses.is_dataclass(child) and not isinstance(child, type):
            check_tree(child, f"{prefix}{f.name}.")
    if isinstance(obj, Checked):  # after the children: a check between fields may read them
        try:
            obj.check()
        except FieldError:
            raise
        except ValueError as e:
            raise FieldError(prefix.rstrip(".") or type(obj).__name__, str(e)) from None

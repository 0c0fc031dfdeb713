"""Progress that suits where it goes: a tqdm bar on a terminal, one log line now and then in a file.

A bar redraws itself with ``\\r`` on every update: in a log file that is one line fragment per
step (tens of kilobytes per episode). Off a terminal, :class:`Progress` logs one line at every
:attr:`ProgressConfig.fraction` of the total or every :attr:`ProgressConfig.interval_s`, whichever
comes first, and one at the end.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

from tqdm import tqdm

__all__ = ["Progress", "ProgressConfig", "is_terminal"]

log = logging.getLogger("r2f.progress")


def is_terminal(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (default: stderr, where bars and logs go) is a terminal."""
    s = sys.stderr if stream is None else stream
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):  # a closed or file-like stream without isatty
        return False


@dataclass(frozen=True)
class ProgressConfig:
    """When a non-terminal gets a progress line."""

    fraction: float = 0.1
    """A line each time this share of the total is done (0.1: every 10 %)."""
    interval_s: float = 30.0
    """A line at least this often (s) while work goes on."""


class Progress:
    """``update(n, **postfix)`` as work is done, ``close()`` at the end.

    Args:
        total: units to do.
        desc: what is counted (shown first on each line).
        unit: the unit's name (``"ep"``, ``"step"``).
        initial: units already done (a resumed run).
        enabled: ``False`` shows nothing.
        terminal: bar or lines; default: whether stderr is a terminal.
        config: the cadence of lines (:class:`ProgressConfig`).
        clock: seconds clock (injectable for tests).
        leave: keep the finished bar on screen (terminal only).
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str,
        *,
        initial: int = 0,
        enabled: bool = True,
        terminal: bool | None = None,
        config: ProgressConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        leave: bool = True,
    ) -> None:
        self.total = int(total)
        self.done = int(initial)
        self.desc = desc
        self.unit = unit
        self._cfg = config or ProgressConfig()
        self._clock = clock
        self._t0 = self._last_t = clock()
        self._last_done = self.done
        self._postfix: dict[str, Any] = {}
        self._enabled = enabled
        on_terminal = is_terminal() if terminal is None else terminal
        self._bar: tqdm[Any] | None = None
        if enabled and on_terminal:
            self._bar = tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=leave)

    def update(self, n: int = 1, **postfix: Any) -> None:
        """``n`` more units done; ``postfix`` (e.g. ``SR="0.80"``) is shown with the count."""
        self.done += n
        self._postfix.update(postfix)
        if self._bar is not None:
            self._bar.update(n)
            if postfix:
                self._bar.set_postfix(**postfix)
            return
        if not self._enabled:
            return
        now = self._clock()
        step = max(1, round(self._cfg.fraction * self.total))
        if self.done // step > self._last_done // step or now - self._last_t >= self._cfg.interval_s:
            self._line(now)

    def _line(self, now: float) -> None:
        self._last_t, self._last_done = now, self.done
        share = f" ({100.0 * self.done / self.total:.0f}%)" if self.total else ""
        extra = "".join(f", {k} {v}" for k, v in self._postfix.items())
        log.info("%s: %d/%d %s%s%s, %.0f s", self.desc, self.done, self.total, self.unit, share, extra,
                 now - self._t0)  # fmt: skip

    def close(self) -> None:
        """The final line (or close the bar)."""
        if self._bar is not None:
            self._bar.close()
        elif self._enabled and self.done != self._last_done:
            self._line(self._clock())

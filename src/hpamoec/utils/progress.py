"""Progress of a long job: a tqdm bar on a terminal, one plain line every N seconds otherwise.

A bar redrawn into a log file or a pipe is unreadable, and tqdm writes nothing there until it
redraws; so unless stdout and stderr are both a terminal (``hpamoec train > log``,
``... > log 2>&1``, a sweep worker), :func:`progress_bar` returns a :class:`ProgressLines`
that prints one line to stdout every ``HPAMOEC_PROGRESS_SECONDS`` seconds (default
:data:`PROGRESS_SECONDS`), as Stable-Baselines3's logger prints its table::

    [15:21:07] progress hpa-moec: 1,024/3,008 step (34%), 51.2 step/s, ETA 39s | length 200, AR 0.78

Both offer the part of tqdm's interface the callers use: ``n``, ``update(k)``,
``set_postfix(mapping)`` (the last episode's metrics), ``refresh()`` (show the line now: a long
evaluation says its ETA after its first step) and ``close()``. Neither counts past its total: a
learner steps all its roads at once, so ``--steps 3000`` on 16 roads ends at 3,008 (train's
``--steps`` help says so), and the total then grows to the count (3,008/3,008, 100 %).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any, Mapping

PROGRESS_SECONDS = 10.0  # seconds between two plain progress lines (HPAMOEC_PROGRESS_SECONDS overrides)
PROGRESS_TAG = "progress"  # the word after the time stamp: how the sweep finds its workers' progress lines


def progress_seconds() -> float:
    """The plain lines' interval: ``HPAMOEC_PROGRESS_SECONDS`` if set (seconds >= 0), else the default."""
    text = os.environ.get("HPAMOEC_PROGRESS_SECONDS", "")
    if not text.strip():
        return PROGRESS_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):  # -5 and nan used to become 0 (a line per step) or inf silently
        raise ValueError(f"HPAMOEC_PROGRESS_SECONDS={text!r}: expected a finite number of seconds >= 0")
    return value


def starting(what: str, file: Any = None) -> None:
    """``[HH:MM:SS] starting WHAT``, printed (flushed) by a long command before its imports and
    set-up, which take 5-20 s on shared cores, so that a piped log shows at once that it began."""
    print(f"[{time.strftime('%H:%M:%S')}] starting {what}", file=file or sys.stdout, flush=True)


def is_progress_line(line: str) -> bool:
    """Whether ``line`` is one of :class:`ProgressLines`' lines."""
    return line[11:11 + len(PROGRESS_TAG) + 1] == PROGRESS_TAG + " " and line.startswith("[")


def fmt_time(s: float) -> str:
    """``42s``, ``3m07s``, ``2h05m``."""
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


def _fmt_value(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


class ProgressLines:
    """tqdm's counting without the bar: a plain line every ``seconds`` and a last one at ``close``."""

    def __init__(self, total: int, initial: int = 0, unit: str = "step", desc: str = "", seconds: float | None = None,
                 file: Any = None):
        self.total, self.n, self.unit, self.desc = int(total), int(initial), unit, desc
        self.seconds = progress_seconds() if seconds is None else float(seconds)
        self.file = file
        self.postfix: dict[str, Any] = {}
        self._t0 = self._last = time.perf_counter()
        self._n0 = self._printed = self.n

    def update(self, k: int = 1) -> None:
        self.n += int(k)
        self.total = max(self.total, self.n)  # the last vector step may pass the budget (module doc)
        if time.perf_counter() - self._last >= self.seconds:
            self._print()

    def set_postfix(self, values: Mapping[str, Any], refresh: bool = False) -> None:
        self.postfix = dict(values)

    def refresh(self) -> None:
        """Print the line now, unless this count was just printed."""
        if self.n != self._printed:
            self._print()

    def close(self) -> None:
        self.refresh()

    def line(self) -> str:
        elapsed = time.perf_counter() - self._t0
        rate = (self.n - self._n0) / elapsed if elapsed > 0 else 0.0
        left = max(0, self.total - self.n)
        eta = fmt_time(left / rate) if rate > 0 else "?"
        pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        text = (f"[{time.strftime('%H:%M:%S')}] {PROGRESS_TAG} {self.desc or 'job'}: {self.n:,}/{self.total:,} "
                f"{self.unit}{pct}, {rate:.3g} {self.unit}/s, elapsed {fmt_time(elapsed)}, ETA {eta}")
        if self.postfix:
            text += " | " + ", ".join(f"{k} {_fmt_value(v)}" for k, v in self.postfix.items())
        return text

    def _print(self) -> None:
        print(self.line(), file=self.file or sys.stdout, flush=True)
        self._last, self._printed = time.perf_counter(), self.n


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # replaced or closed streams
        return False


def _terminal_width(stream: Any) -> int | None:
    """Columns of the terminal behind ``stream``: 0 when it reports none (a 0x0 pty: `script -c`,
    some CI runners, `docker exec -t`), where a tqdm bar would draw nothing at all; None when the
    stream has no terminal size to ask for (a stand-in stream that says it is a terminal)."""
    try:
        return int(os.get_terminal_size(stream.fileno()).columns)
    except (AttributeError, ValueError, OSError):
        return None


def progress_bar(total: int, initial: int = 0, unit: str = "step", desc: str = "") -> Any:
    """A tqdm bar (on stderr) when stdout and stderr are terminals of some width, else
    :class:`ProgressLines` (plain lines on stdout, where a redirected command's output goes; also
    on a terminal that reports 0 columns)."""
    if _is_terminal(sys.stdout) and _is_terminal(sys.stderr) and _terminal_width(sys.stderr) != 0:
        from tqdm.auto import tqdm

        class Bar(tqdm):
            def update(self, n: float | None = 1) -> bool | None:
                if self.total is not None and n is not None and self.n + n > self.total:
                    self.total = self.n + n  # the last vector step may pass the budget (module doc)
                return super().update(n)

        return Bar(total=total, initial=initial, unit=unit, desc=desc)
    return ProgressLines(total, initial=initial, unit=unit, desc=desc)

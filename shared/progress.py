"""Progress of long work on stderr, readable both in a terminal and in a log file: the one helper every progress
site uses (:func:`progress`).

On a terminal it is a tqdm bar (redrawn in place). When stderr is not a terminal (a log file, a pipe, a Prefect
worker), it is a plain line every ``interval`` seconds (default 5, ``EXPLOREGS_PROGRESS_INTERVAL``) and one at the
end, never carriage-return redraws: ``[progress] train: 120/400 it (30%), 6.1 it/s, 20 s elapsed, loss=0.05``.
tqdm is imported only for a terminal."""

from __future__ import annotations

import contextvars
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import IO, Any

DEFAULT_INTERVAL = 5.0
_OBSERVER: contextvars.ContextVar[Callable[[str, float, float | None, str], None] | None] = \
    contextvars.ContextVar("exploregs_progress_observer", default=None)


def observe(callback: Callable[[str, float, float | None, str], None] | None) -> contextvars.Token:
    """Also hand every progress update in this context (threads that copy it too) to ``callback(desc, n, total,
    line)``, e.g. the streaming server's ``result/progress``; reset with ``_OBSERVER.reset(token)``."""
    return _OBSERVER.set(callback)


def _interval() -> float:
    try:
        return max(0.0, float(os.environ.get("EXPLOREGS_PROGRESS_INTERVAL", DEFAULT_INTERVAL)))
    except ValueError:
        return DEFAULT_INTERVAL


def is_terminal(stream: IO | None = None) -> bool:
    """Whether ``stream`` (default stderr) is an interactive terminal."""
    s = stream if stream is not None else sys.stderr
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):
        return False


class LineProgress:
    """The non-terminal twin of a tqdm bar (the subset of its API the project uses): a line every ``interval``
    seconds and a last one at :meth:`close`."""

    def __init__(self, iterable: Iterable | None = None, total: float | None = None, desc: str = "",
                 unit: str = "it", stream: IO | None = None, interval: float | None = None,
                 disable: bool = False) -> None:
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total, self.desc, self.unit, self.disable = total, desc, unit, disable
        self.stream = stream
        self.interval = _interval() if interval is None else interval
        self.n: float = 0
        self.postfix: dict[str, Any] = {}
        self.t0 = self.last = time.monotonic()
        self.closed = False

    def __iter__(self) -> Iterator:
        try:
            for x in self.iterable or ():
                yield x
                self.update(1)
        finally:
            self.close()

    def __len__(self) -> int:
        return int(self.total or 0)

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def line(self) -> str:
        el = time.monotonic() - self.t0
        done = f"{self.n:g}/{self.total:g} {self.unit}" if self.total else f"{self.n:g} {self.unit}"
        pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        rate = f", {self.n / el:.1f} {self.unit}/s" if el > 0 and self.n else ""
        post = "".join(f", {k}={v}" for k, v in self.postfix.items())
        return f"[progress] {self.desc or 'work'}: {done}{pct}{rate}, {el:.0f} s elapsed{post}"

    def _emit(self) -> None:
        s = self.stream if self.stream is not None else sys.stderr
        print(self.line(), file=s, flush=True)
        self.last = time.monotonic()

    def refresh(self) -> None:
        if not self.disable and time.monotonic() - self.last >= self.interval:
            self._emit()

    def update(self, n: float = 1) -> None:
        self.n += n
        self.refresh()
        cb = _OBSERVER.get()
        if cb is not None:
            cb(self.desc, self.n, self.total, self.line())

    def set_postfix(self, ordered_dict: dict | None = None, refresh: bool = True, **kw: Any) -> None:
        self.postfix = {**(ordered_dict or {}), **kw}
        if refresh:
            self.refresh()

    def set_description(self, desc: str, refresh: bool = True) -> None:
        self.desc = desc
        if refresh:
            self.refresh()

    def close(self) -> None:
        if not self.closed and not self.disable and (self.n or self.total):
            self._emit()
        self.closed = True


def progress(iterable: Iterable | None = None, total: float | None = None, desc: str = "", unit: str = "it",
             enabled: bool = True, stream: IO | None = None, interval: float | None = None) -> Any:
    """A progress bar over ``iterable`` (or updated by hand with ``update``/``set_postfix``/``close``): tqdm on a
    terminal, :class:`LineProgress` otherwise (see the module docs). ``enabled=False`` prints nothing."""
    s = stream if stream is not None else sys.stderr
    if enabled and is_terminal(s) and _OBSERVER.get() is None:
        try:
            from tqdm import tqdm

            return tqdm(iterable, total=total, desc=desc, unit=unit, file=s, leave=False, dynamic_ncols=True)
        except ImportError:
            pass
    return LineProgress(iterable, total, desc, unit, stream, interval, disable=not enabled)

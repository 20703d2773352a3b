"""Progress of long runs: per-stage lines and a periodic "simulated t of T" line, to one stream.

A run reports through :func:`report` (a stage starts or ends) and, for every simulation, through
:func:`periodic` (``vsdrake.diagrams.simulation`` makes it a ``Simulator`` monitor; it prints at most every
:data:`PERIOD_S` seconds of wall time, so a run shorter than that stays silent). Nothing is printed unless a caller turned it on with
:func:`reporting`: ``vsdrake run`` does, to stderr, so stdout keeps the summary; :func:`vsdrake.run` does
when ``quiet=False``. The setting is a context variable, so threads and notebooks do not share it.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from dataclasses import dataclass, field

__all__ = ["PERIOD_S", "reporting", "report", "periodic", "active"]

#: The longest silence of a reported run (s of wall time).
PERIOD_S = 5.0


@dataclass
class _Reporter:
    stream: object
    label: str
    start: float = field(default_factory=time.monotonic)

    def line(self, text: str) -> None:
        elapsed = time.monotonic() - self.start
        print(f"[{self.label} {elapsed:6.1f} s] {text}", file=self.stream, flush=True)


_REPORTER: contextvars.ContextVar[_Reporter | None] = contextvars.ContextVar("vsdrake_progress", default=None)


@contextlib.contextmanager
def reporting(stream, label: str):
    """Within the block, progress goes to ``stream`` (None: nowhere), each line prefixed with ``label``."""
    token = _REPORTER.set(None if stream is None else _Reporter(stream, label))
    try:
        yield
    finally:
        _REPORTER.reset(token)


def active() -> bool:
    """Progress is being reported."""
    return _REPORTER.get() is not None


def report(text: str) -> None:
    """One progress line (a stage started or ended), if progress is on."""
    reporter = _REPORTER.get()
    if reporter is not None:
        reporter.line(text)


def periodic(what: str, total: float, unit: str = "s"):
    """A callable ``tick(done)`` that prints ``what done of total`` at most every :data:`PERIOD_S` s of wall time
    (with the rate), or None when progress is off (so the caller adds no cost)."""
    reporter = _REPORTER.get()
    if reporter is None:
        return None
    t0 = time.monotonic()
    state = {"next": t0 + PERIOD_S}

    def tick(done: float) -> None:
        now = time.monotonic()
        if now >= state["next"]:
            state["next"] = now + PERIOD_S
            rate = done / (now - t0)
            per = "x real time" if unit == "s" else f" {unit}/s"
            reporter.line(f"{what} {done:.3g} of {total:g} {unit} ({100 * done / total:.0f} %, {rate:.2g}{per})")

    return tick

"""Progress of a sweep: runs done / failed / remaining, rate and ETA.

On a terminal it is a tqdm bar; elsewhere (logs, CI, notebooks' captured output) one line
every ``interval`` seconds and one at the end.
"""

from __future__ import annotations

import sys
import time

from vsdrake.errors import InvalidArgumentError

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float | None) -> str:
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class Progress:
    """Counts finished runs of the ``total`` still to run (tasks already on disk are not counted).

    Parameters
    ----------
    total : int
        Runs this invocation has to do.
    mode : {"auto", "bar", "log", "none"}
        ``"auto"``: a bar on a terminal, log lines otherwise.
    """

    def __init__(self, total: int, *, mode: str = "auto", stream=None, interval: float = 10.0, label: str = "sweep"):
        if mode not in ("auto", "bar", "log", "none"):
            raise InvalidArgumentError(f"progress mode must be auto, bar, log or none; got {mode!r}")
        self.stream = sys.stderr if stream is None else stream
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.mode, self.total, self.label, self.interval = mode, int(total), label, interval
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last_line = self.t0
        self._bar = None
        if mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total, unit="run", file=self.stream, desc=label, dynamic_ncols=True, smoothing=0.1
            )
            self._bar.set_postfix_str(self._postfix(), refresh=False)

    @property
    def remaining(self) -> int:
        return self.total - self.done

    def rate_per_min(self) -> float | None:
        elapsed = time.monotonic() - self.t0
        return self.done / elapsed * 60.0 if self.done and elapsed > 0 else None

    def eta_s(self) -> float | None:
        rate = self.rate_per_min()
        return self.remaining / rate * 60.0 if rate else None

    def _postfix(self) -> str:
        return f"failed={self.failed} remaining={self.remaining}"

    def line(self) -> str:
        rate = self.rate_per_min()
        rate_text = f"{rate:.1f} runs/min" if rate else "- runs/min"
        return (
            f"[{self.label}] {self.done}/{self.total} done, {self.failed} failed, {self.remaining} remaining, "
            f"{rate_text}, ETA {format_duration(self.eta_s())}"
        )

    def update(self, *, failed: bool = False) -> None:
        self.done += 1
        self.failed += int(failed)
        if self._bar is not None:
            self._bar.set_postfix_str(self._postfix(), refresh=False)
            self._bar.update(1)
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last_line >= self.interval:
                self._last_line = now
                print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.mode != "none":
            print(self.line(), file=self.stream, flush=True)

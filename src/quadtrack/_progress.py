"""One progress style for every long step: ``tqdm`` on a terminal, plain lines otherwise.

:func:`step` wraps a step of unknown length (a compile, writing a page): silent when it takes
less than ``after`` seconds, otherwise it says what it is doing, on a terminal with a ``tqdm``
counter of the elapsed seconds, and how long it took. Counted work (runs of a campaign, trials
of a tuning) uses ``tqdm`` bars directly.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Counter", "step"]


@contextmanager
def step(desc: str, *, after: float = 2.0, stream=None) -> Iterator[None]:
    """Say ``desc`` if the block takes longer than ``after`` seconds, then its time."""
    out = stream if stream is not None else sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    t0 = time.perf_counter()
    stop = threading.Event()
    shown: list = []

    def watch() -> None:
        if stop.wait(after):
            return
        if tty:
            from tqdm import tqdm

            bar = tqdm(desc=desc, total=None, file=out, unit="s", leave=True,
                       bar_format="{desc}: {elapsed}")
            shown.append(bar)
            while not stop.wait(0.5):
                bar.refresh()
        else:
            out.write(f"{desc} ...\n")
            out.flush()
            shown.append(None)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()
        if shown:
            dt = time.perf_counter() - t0
            if shown[0] is not None:
                shown[0].close()
            else:
                out.write(f"{desc}: done in {dt:.1f} s\n")
                out.flush()


class Counter:
    """Counted work (``unit`` s): a ``tqdm`` bar on a terminal (or where ``enabled``), otherwise
    a line every tenth of the work with its rate and ETA; nothing where ``enabled`` is False."""

    def __init__(self, total: int, desc: str, enabled: bool | None = None, unit: str = "run"):
        self.total, self.done, self.t0, self.unit = total, 0, time.perf_counter(), unit
        tty = sys.stderr.isatty()
        self.bar = None
        self.quiet = enabled is False
        if not self.quiet and (tty or enabled):
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                            dynamic_ncols=True, smoothing=0.1)
        self.next_line = total / 10

    def update(self, n: int) -> None:
        """``n`` more done."""
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif not self.quiet and self.total and self.done >= self.next_line:
            el = time.perf_counter() - self.t0
            rate = self.done / el if el else float("inf")
            eta = (self.total - self.done) / rate if rate else float("inf")
            print(f"  {self.done}/{self.total} {self.unit}s, {rate:.1f} {self.unit}s/s, "
                  f"ETA {eta:.0f} s", file=sys.stderr, flush=True)
            self.next_line += self.total / 10

    def set(self, done: int, note: str = "") -> None:
        """``done`` in all (work resumed starts past zero), with a note beside the bar."""
        if self.bar is not None:
            if note:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(done - self.done)
            self.done = done
        else:
            self.update(done - self.done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

"""Progress bars for long runs: tqdm on stderr, silent when asked or when stderr is not a terminal.

>>> with progress_bar(10.0, "case1", unit="s") as bar:   # doctest: +SKIP
...     simulate(..., progress=bar.to)

:func:`progress_bar` returns a :class:`Progress` either way, so callers never branch on
whether a bar is shown. The bar appears only after about a second, so short runs print
nothing.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["Progress", "progress_bar", "bars_enabled"]


def bars_enabled(quiet: bool = False, stream: Any = None) -> bool:
    """True unless ``quiet`` or ``stream`` (default stderr) is not a terminal."""
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """A progress bar over ``total`` units (no output when ``enabled`` is False).

    Parameters
    ----------
    total : float
        Final value (seconds of simulated time, number of frames, ...).
    desc : str
        Label shown before the bar.
    unit : str
        Unit shown after the rate.
    enabled : bool
        Show the bar.
    delay : float
        Seconds before the bar first appears.
    """

    def __init__(self, total: float, desc: str = "", *, unit: str = "it", enabled: bool = True,
                 delay: float = 1.0, stream: Any = None) -> None:
        self.total = float(total)
        self.n = 0.0
        self._bar = None
        if enabled:
            from tqdm import tqdm

            fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} " + unit + " [{elapsed}<{remaining}]"
            self._bar = tqdm(total=self.total, desc=desc, unit=unit, delay=delay, leave=False,
                             file=stream if stream is not None else sys.stderr, bar_format=fmt,
                             dynamic_ncols=True)

    @property
    def shown(self) -> bool:
        """True if a bar is drawn."""
        return self._bar is not None

    def to(self, value: float) -> None:
        """Advance the bar to ``value`` (never backwards); usable as simulate's ``progress``."""
        value = min(float(value), self.total)
        if value > self.n:
            if self._bar is not None:
                self._bar.update(value - self.n)
            self.n = value

    def update(self, step: float = 1.0) -> None:
        """Advance the bar by ``step``."""
        self.to(self.n + step)

    def close(self) -> None:
        """Remove the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress_bar(total: float, desc: str = "", *, unit: str = "it", quiet: bool = False,
                 delay: float = 1.0) -> Progress:
    """A :class:`Progress` on stderr, disabled when ``quiet`` or stderr is not a terminal."""
    return Progress(total, desc, unit=unit, enabled=bars_enabled(quiet), delay=delay)

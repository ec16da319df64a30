"""Progress of a long command, on a terminal and off it (CI logs, pipes).

On a terminal a bar is redrawn in place; elsewhere one plain line is written every
:data:`EVERY` seconds (``label: 1200/5000 steps (24 %), 0:41 elapsed, about 2:10 left``).
Nothing is written for a task that ends within its first :data:`EVERY` seconds, so short
commands stay quiet and their output stays that of a finished command.
"""

import sys
import time

__all__ = ["Progress", "EVERY", "clock"]

#: Seconds between two lines off a terminal (and before the first one anywhere).
EVERY = 5.0


def clock(seconds):
    """``m:ss`` (or ``h:mm:ss``) of a duration."""
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Report ``done`` of ``total`` units of a task: call it with the count done so far.

    ``extra``: a callable returning text appended to each report (say, the failures so far).
    """

    def __init__(self, label, total, unit="", stream=None, every=EVERY, extra=None):
        self.label, self.total, self.unit = label, max(int(total), 1), unit
        self.stream = sys.stderr if stream is None else stream
        self.every, self.extra = every, extra
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.started = time.monotonic()
        self.last = self.started          # the latest line written (off a terminal)
        self.drawn = False
        self.done = 0

    def __call__(self, done, total=None):
        self.done = done
        if total is not None:
            self.total = max(int(total), 1)
        now = time.monotonic()
        if now - self.started < self.every:
            return
        if self.tty:
            self._write("\r" + self.text(now, bar=True) + " ")
            self.drawn = True
        elif now - self.last >= self.every or done >= self.total:
            self.last = now
            self._write(self.text(now) + "\n")

    def text(self, now=None, bar=False):
        now = time.monotonic() if now is None else now
        elapsed = now - self.started
        frac = min(1.0, self.done / self.total)
        head = f"  {self.label} [{'#' * int(25 * frac):<25}]" if bar else f"{self.label}:"
        line = f"{head} {self.done}/{self.total} {self.unit} ({100 * frac:.0f} %), {clock(elapsed)} elapsed"
        if 0 < self.done < self.total:
            line += f", about {clock(elapsed / self.done * (self.total - self.done))} left"
        if self.extra is not None:
            line += self.extra()
        return line.replace("  (", " (")

    def close(self):
        """End the bar's line on a terminal (nothing off it)."""
        if self.drawn:
            self._write("\n")
            self.drawn = False

    def _write(self, text):
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):      # a closed pipe must not end the run
            pass

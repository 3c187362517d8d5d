"""A dependency-free progress display for long runs (stderr).

On a terminal it redraws one line; otherwise (logs, CI) it prints a line about
every 10% of the frames.
"""

from __future__ import annotations

import sys


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """frame k/N, simulated time, steps/s and ETA."""

    def __init__(self, total: int, enabled: bool = True, stream=None, rate_unit: str = "steps/s"):
        self.total = max(total, 1)
        self.rate_unit = rate_unit
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._drawn = False

    def note(self, text: str):
        """A line of its own (e.g. what the run is doing before its first frame)."""
        if self.enabled:
            self.stream.write(f"snowsim: {text}\n")
            self.stream.flush()

    def update(self, k: int, sim_time: float, steps_per_s: float, elapsed: float, eta: float | None = None):
        """Frame k of total done at simulated time sim_time; steps_per_s in ``rate_unit``; eta: the
        seconds left (default: from the mean time per frame so far)."""
        if not self.enabled:
            return
        frac = k / self.total
        if eta is None:
            eta = elapsed / frac - elapsed if frac > 0 else 0.0
        width = 24
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        line = (f"[{bar}] frame {k}/{self.total}  t = {sim_time:.4f} s  "
                f"{steps_per_s:,.0f} {self.rate_unit}  elapsed {_hms(elapsed)}  ETA {_hms(eta)}")
        if self.tty:
            self.stream.write("\r" + line)
            self._drawn = True
        else:
            decile = int(10 * frac)
            if decile != self._last_decile:
                self._last_decile = decile
                self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.enabled and self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()

"""A progress bar on stderr for runs longer than about a second (tqdm, imported lazily)."""
from __future__ import annotations

import sys
import time

DELAY = 1.0  # seconds of wall time before a bar appears


class Progress:
    """`update(t)` as the simulation advances; `close()` at the end.

    enabled: None -> only if stderr is a terminal; False -> never; True -> always.
    """

    def __init__(self, start: float, stop: float, enabled=None, label: str = "simulate"):
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.enabled = bool(enabled)
        self.start, self.stop, self.label = start, stop, label
        self.t0 = time.perf_counter()
        self.bar = None
        self.done = 0.0

    def update(self, t: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < DELAY:
                return
            from tqdm import tqdm

            self.bar = tqdm(total=round(self.stop - self.start, 12), file=sys.stderr,
                            desc=self.label, unit="s", unit_scale=False, leave=False,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.4g}/{total:.4g} s "
                                       "[{elapsed}<{remaining}]")
        advance = (t - self.start) - self.done
        if advance > 0:
            self.bar.update(advance)
            self.done += advance

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

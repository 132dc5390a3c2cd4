"""Progress bars of the long commands (`lift track`, `generate`, `bench`, `reports`): tqdm on stderr,
with the rate and ETA; `--quiet` turns them off. Output lines are printed above the bar and flushed,
so a log written to a file shows them as they happen."""

from __future__ import annotations

import re
import sys

_FRAME = re.compile(r"^frame (\d+)/(\d+)")
_RESUME = re.compile(r"^resuming after frame (\d+)")


def add_quiet_argument(p) -> None:
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars (result lines only)")


def say(line: str, bar=None) -> None:
    """Print a line (flushed) without breaking a bar that is on screen."""
    if bar is not None:
        bar.write(line, file=sys.stdout)
    else:
        print(line, flush=True)
    sys.stdout.flush()


def bar(total: int | None, desc: str, unit: str = "frame", quiet: bool = False, leave: bool = True, position=None):
    """A tqdm bar on stderr, or None when quiet."""
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=leave,
                position=position, mininterval=0.5 if sys.stderr.isatty() else 5.0)


class FrameLog:
    """A `log` callback for lift_nb.harness.track_sequence that drives a frame bar.

    The run loop logs "frame i/n: ..." after each frame and "resuming after frame k" on a resume; those
    move the bar (a frame line is printed too when it says more than its time: NOT TRACKED, flags).
    Every other line is printed. Quiet: no bar; frame lines only when they say more than their time.
    """

    def __init__(self, desc: str, quiet: bool = False, leave: bool = True, echo_frames: bool = False):
        self.desc, self.quiet, self.leave, self.echo_frames = desc, quiet, leave, echo_frames
        self.bar = None

    def _ensure(self, total: int) -> None:
        if self.bar is None and not self.quiet:
            self.bar = bar(total, self.desc, quiet=self.quiet, leave=self.leave)

    def __call__(self, line: str) -> None:
        m = _FRAME.match(line)
        if m:
            i, n = int(m.group(1)), int(m.group(2))
            self._ensure(n)
            if self.bar is not None:
                self.bar.total = n
                self.bar.update(i + 1 - self.bar.n)
            extra = "NOT TRACKED" in line or "flags:" in line
            if self.echo_frames or extra or (self.bar is None and not self.quiet):
                say(line, self.bar)
            return
        m = _RESUME.match(line)
        if m and self.bar is None and not self.quiet:
            self.bar = bar(None, self.desc, leave=self.leave)
            self.bar.update(int(m.group(1)) + 1)
        say(line, self.bar)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

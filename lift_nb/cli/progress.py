"""Progress bars of the long commands (`lift track`, `generate`, `bench`, `reports`): tqdm on stderr,
with the rate and ETA; `--quiet` turns them off. Output lines are printed above the bar and flushed,
so a log written to a file shows them as they happen. The jobs report progress as events
(lift_nb.progress); :class:`lift_nb.progress.TqdmProgress` draws them."""

from __future__ import annotations

import sys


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

"""Progress as events: long jobs (the run loop, the generator, the bench) call a callback with a
:class:`Progress` and never format a bar themselves; the CLI turns the events into tqdm bars
(:class:`TqdmProgress`), a notebook into an ipywidgets bar (:class:`WidgetProgress`).

A job reports phases by `stage` name. A stage with `total=None` has no known length (set-up: building
a scene, opening a sequence) and shows as a spinner with its label; a counted stage starts its own bar,
so the set-up time never skews the frames' rate and ETA.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class Progress:
    """One progress event.

    Attributes:
        stage: the phase, e.g. "set-up", "track", "render", "bench".
        done: units finished in this stage (frames, tasks).
        total: units in this stage, or None while its length is unknown.
        detail: a one-line description of the last unit ("frame 3/8: 1.42 s") or of the phase.
        notable: True when the detail says more than a time (a frame not tracked, flags): consumers
            that hide details behind a bar still print it.
    """

    stage: str
    done: int
    total: int | None
    detail: str = ""
    notable: bool = False


ProgressCallback = Callable[[Progress], None]


def emit(callback: ProgressCallback | None, stage: str, done: int, total: int | None, detail: str = "",
         notable: bool = False) -> None:
    """Call `callback` with one event (no-op without a callback)."""
    if callback is not None:
        callback(Progress(stage, done, total, detail, notable))


class TqdmProgress:
    """Events → tqdm bars on stderr, one per stage (a new stage closes the previous bar).

    Args:
        label: the bars' prefix, e.g. "lift box_shiny_slide".
        quiet: no bars; only notable details are printed (to stdout, flushed).
        echo: print every detail above the bar, not only notable ones.
    """

    def __init__(self, label: str, quiet: bool = False, echo: bool = False, leave: bool = True):
        self.label, self.quiet, self.echo, self.leave = label, quiet, echo, leave
        self.stage, self.bar, self.desc = None, None, label

    def _open(self, event: Progress) -> None:
        from tqdm import tqdm

        self.close()
        counted = event.total is not None
        self.desc = self.label if counted and event.stage in ("track", "render", "bench") else \
            f"{self.label} · {event.stage}"
        self.bar = tqdm(total=event.total, desc=self.desc, unit="run" if event.stage == "bench" else "frame",
                        file=sys.stderr, dynamic_ncols=True, leave=self.leave and counted,
                        mininterval=0.5 if sys.stderr.isatty() else 5.0,
                        bar_format=None if counted else "{desc} [{elapsed}]")
        self.stage = event.stage

    def __call__(self, event: Progress) -> None:
        if not self.quiet:
            if event.stage != self.stage or self.bar is None:
                self._open(event)
            if event.total is not None:
                self.bar.total = event.total
                self.bar.update(event.done - self.bar.n)
            elif event.detail:  # a spinner: its label says what is being done
                self.bar.set_description_str(f"{self.desc}: {event.detail}", refresh=True)
        if event.total is not None and event.detail and (event.notable or self.echo):
            self.write(event.detail)

    def write(self, line: str) -> None:
        """Print a line (flushed) above the bar."""
        if self.bar is not None:
            self.bar.write(line, file=sys.stdout)
        else:
            print(line, flush=True)
        sys.stdout.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar, self.stage = None, None


class WidgetProgress:
    """Events → an ipywidgets progress bar with a label (displayed on first use); headless (no
    widgets, or not interactive) it keeps the last event only. Its `last` attribute is that event."""

    def __init__(self, label: str, display_widget: bool = True):
        self.label, self.display_widget = label, display_widget
        self.bar = self.text = None
        self.last: Progress | None = None

    def __call__(self, event: Progress) -> None:
        self.last = event
        if not self.display_widget:
            return
        if self.bar is None:
            import ipywidgets as w
            from IPython.display import display

            self.bar = w.IntProgress(min=0, max=1, description=self.label, layout=w.Layout(width="60%"))
            self.text = w.Label()
            display(w.HBox([self.bar, self.text]))
        if event.total is None:
            self.bar.bar_style, self.bar.max, self.bar.value = "info", 1, 0
            self.text.value = f"{event.stage}: {event.detail}"
        else:
            self.bar.bar_style = "success" if event.done >= event.total else ""
            self.bar.max, self.bar.value = max(event.total, 1), event.done
            self.text.value = f"{event.stage} {event.done}/{event.total}" + (f" · {event.detail}" if event.detail else "")

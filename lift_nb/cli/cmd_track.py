"""`lift track SEQ --out OUT --method NAME [--preset P] [--set PATH=VALUE ...]`: run a tracking method
over a sequence (resumable)."""

from __future__ import annotations

import argparse
from pathlib import Path


class _Once:
    """Adds each option string once, so methods that share an option (e.g. --segmentation) can all
    declare it."""

    def __init__(self, parser: argparse.ArgumentParser):
        self.parser = parser
        self.seen: set[str] = set()

    def add(self, flags, kwargs) -> None:
        if any(f in self.seen for f in flags):
            return
        self.seen.update(flags)
        self.parser.add_argument(*flags, **{"default": None, **kwargs})


def add_method_arguments(p: argparse.ArgumentParser) -> None:
    from ..harness import available_methods

    once = _Once(p)
    for cls in available_methods().values():
        for opt in cls.options:
            once.add(opt.flags, opt.kwargs)


def method_options(name: str, args) -> dict:
    """The options of method `name` from parsed args: its shortcuts, then every --set PATH=VALUE."""
    from ..config import parse_assignments
    from ..harness import get_method

    return {**get_method(name).options_from_args(args), **parse_assignments(args.set)}


def bench_options(names: list[str], args) -> dict[str, dict]:
    """Per-method options for a bench: each shortcut and --set goes to the methods that know it; a
    --set that no method knows is an error."""
    from ..config import parse_assignments
    from ..errors import LiftDataError
    from ..harness import get_method

    sets = parse_assignments(args.set)
    for path in sets:
        if not any(get_method(n).knows(path) for n in names):
            detail = ""
            for n in names:  # the error with close matches, from the first method that has a config
                try:
                    get_method(n).from_options({path: sets[path]})
                except LiftDataError as exc:
                    detail = f" ({exc})"
                    break
            raise LiftDataError(f"--set {path}: no method of {names} has this setting{detail}")
    return {n: {**get_method(n).options_from_args(args),
                **{k: v for k, v in sets.items() if get_method(n).knows(k)}} for n in names}


def add_set_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=None, metavar="PATH=VALUE",
                   help="any setting of the method's config tree by dotted path, e.g. --set refine.views_per_step=4 "
                        "(repeatable; `lift config --show` lists them)")


def run(args) -> int:
    from ..errors import LiftDataError
    from ..harness import available_methods, track_sequence
    from ..harness.registry import method_help, unavailable_providers

    if args.list:
        for name, cls in available_methods().items():
            print(f"{name:24s} {method_help(name)}")
        for mod, err in unavailable_providers().items():
            print(f"(not available: {mod}: {err})")
        return 0
    if not args.seq or not args.out:
        raise LiftDataError("give SEQ and --out OUT (or --list)")
    init = None
    if args.init_pose:
        from ..io.results import read_poses

        init = read_poses(args.init_pose)[0]
    from ..harness import make_method
    from ..progress import TqdmProgress
    from .progress import bar

    bars = TqdmProgress(f"{args.method} {Path(args.seq).name}", quiet=args.quiet)
    method = make_method(args.method, method_options(args.method, args))
    if args.verbose and not args.quiet and hasattr(method, "step_bar"):
        method.step_bar = lambda desc, total: bar(total, desc, unit="step", leave=False, position=1)
    try:
        res = track_sequence(args.seq, args.out, method,
                             depth_source=args.depth_source, init_pose=init, max_frames=args.max_frames,
                             overwrite=args.overwrite, log=bars.write, progress=bars, perturb=args.noise_seed)
    finally:
        bars.close()
    done = len(res.records)
    print(f"{args.method}: {done} frames logged ({res.computed} computed now) in {res.out}")
    if res.metrics is not None:
        from .cmd_eval import format_metrics

        print(format_metrics(res.metrics))
    return 0


def register(sub) -> None:
    from ..harness import default_method
    from .progress import add_quiet_argument

    p = sub.add_parser("track", help="track the object through a sequence with a registered method (resumable)")
    p.add_argument("seq", nargs="?", help="LiFT sequence folder")
    p.add_argument("--out", help="run folder (poses, metrics.json, BOP CSV, frames.jsonl)")
    p.add_argument("--method", default=default_method(), help="tracking method (lift track --list)")
    p.add_argument("--list", action="store_true", help="list the registered methods")
    p.add_argument("--depth-source", default="sensor", choices=["sensor", "gt"],
                   help="depth/ (simulated or real sensor, default) or depth_gt/ (exact, synthetic sequences)")
    p.add_argument("--init-pose", default=None, help="poses file whose first pose starts the run (default: GT)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames (resumable)")
    p.add_argument("--overwrite", action="store_true", help="discard a run with other settings in --out")
    p.add_argument("--noise-seed", type=int, default=None, metavar="N",
                   help="track the sequence as a real rig would record it: calibration error, per-view gain, "
                        "vignetting, defocus, shot and read noise drawn by seed N (lift_nb.synthetic.perturb); "
                        "the ground truth is unchanged")
    add_set_argument(p)
    add_quiet_argument(p)
    p.add_argument("--verbose", "-v", action="store_true",
                   help="also a bar for each frame's training and refinement steps (methods that have steps)")
    add_method_arguments(p)
    p.set_defaults(func=run)

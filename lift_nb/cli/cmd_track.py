"""`lift track SEQ --out OUT --method NAME`: run a tracking method over a sequence (resumable)."""

from __future__ import annotations

import argparse
import json


def parse_opts(pairs: list[str] | None) -> dict:
    """['voxel_fractions=[0.1,0.05]', 'constant_velocity=false'] → dict (JSON values, else strings)."""
    from ..errors import LiftDataError

    out = {}
    for item in pairs or []:
        if "=" not in item:
            raise LiftDataError(f"--opt expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            val = json.loads(v)
        except json.JSONDecodeError:
            val = {"true": True, "false": False, "none": None}.get(v.lower(), v)
        out[k.strip().replace("-", "_")] = tuple(val) if isinstance(val, list) else val
    return out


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
    from ..tracking import available_methods

    once = _Once(p)
    for cls in available_methods().values():
        for opt in cls.options:
            once.add(opt.flags, opt.kwargs)


def method_options(name: str, args, strict: bool = True) -> dict:
    """The options of method `name` from parsed args; with strict=False, --opt keys the method does
    not know are dropped (a bench runs several methods with one command line)."""
    from dataclasses import fields

    from ..tracking import get_method

    cls = get_method(name)
    extra = parse_opts(args.opt)
    if not strict:
        known = {f.name for f in fields(cls.config_class)} if cls.config_class is not None else set()
        extra = {k: v for k, v in extra.items() if k in known}
    return {**cls.options_from_args(args), **extra}


def run(args) -> int:
    from ..errors import LiftDataError
    from ..tracking import available_methods, track_sequence
    from ..tracking.registry import unavailable_providers

    if args.list:
        for name, cls in available_methods().items():
            print(f"{name:15s} {cls.help}")
        for mod, err in unavailable_providers().items():
            print(f"(not available: {mod}: {err})")
        return 0
    if not args.seq or not args.out:
        raise LiftDataError("give SEQ and --out OUT (or --list)")
    init = None
    if args.init_pose:
        from ..io.results import read_poses

        init = read_poses(args.init_pose)[0]
    res = track_sequence(args.seq, args.out, args.method, method_options(args.method, args),
                         depth_source=args.depth_source, init_pose=init, max_frames=args.max_frames,
                         overwrite=args.overwrite, log=lambda s: print(s, flush=True))
    done = len(res.records)
    print(f"{args.method}: {done} frames logged ({res.computed} computed now) in {res.out}")
    if res.metrics is not None:
        from .cmd_eval import format_metrics

        print(format_metrics(res.metrics))
    return 0


def register(sub) -> None:
    from ..tracking import default_method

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
    p.add_argument("--opt", action="append", default=None, metavar="KEY=VALUE",
                   help="method config field, e.g. --opt constant_velocity=false (repeatable)")
    add_method_arguments(p)
    p.set_defaults(func=run)

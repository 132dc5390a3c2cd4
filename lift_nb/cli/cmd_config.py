"""`lift config --show [--preset paper] [--ablation A] [--set PATH=VALUE ...] [--json]`: the method's
config tree with every setting's value and description."""

from __future__ import annotations

import json


def run(args) -> int:
    from ..config import describe, parse_assignments
    from ..method.presets import build_config

    cfg = build_config(args.preset, args.ablation, parse_assignments(args.set)).resolved()
    if args.json:
        print(json.dumps(cfg.to_dict(), indent=2))
    else:
        print(f"# LiFT config tree: preset {args.preset}, ablation {args.ablation}; "
              "set any line with --set PATH=VALUE")
        print(describe(cfg))
    return 0


def register(sub) -> None:
    from ..method.presets import ABLATIONS, PRESETS
    from .cmd_track import add_set_argument

    p = sub.add_parser("config", help="print the method's config tree (defaults, a preset, overrides)")
    p.add_argument("--show", action="store_true", help="print the tree (the default action)")
    p.add_argument("--preset", choices=tuple(PRESETS), default="fast")
    p.add_argument("--ablation", choices=tuple(ABLATIONS), default="full")
    p.add_argument("--json", action="store_true", help="the resolved tree as JSON (as run.json records it)")
    add_set_argument(p)
    p.set_defaults(func=run)

"""`lift data list` / `lift data fetch NAME`: the real light fields of lift_nb/io/real_data.json."""

from __future__ import annotations


def run_list(args) -> int:
    from ..io.fetch import catalogue

    cat = catalogue()
    for name, entry in sorted(cat["datasets"].items()):
        size = sum(f["bytes"] for f in entry["files"]) / 1e6
        print(f"{name:16s} {size:5.0f} MB  {entry['title']}; licence: {entry['licence']}")
    for family, text in sorted(cat.get("elsewhere", {}).items()):
        print(f"{family + '/...':16s}   -    {text}")
    return 0


def run_fetch(args) -> int:
    import sys

    from ..io.fetch import fetch

    for name in args.names:
        folder = fetch(name, dest=args.dest, mirror=args.mirror, timeout=args.timeout,
                       log=(lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True)))
        print(folder)
    return 0


def register(sub) -> None:
    p = sub.add_parser("data", help="list or fetch the real light fields (HCI scenes, a Lytro capture)")
    dsub = p.add_subparsers(dest="data_command", metavar="ACTION")
    dsub.required = True
    q = dsub.add_parser("list", help="the datasets lift data fetch knows")
    q.set_defaults(func=run_list)
    q = dsub.add_parser("fetch", help="download datasets into data/real/NAME, checksummed and checked")
    q.add_argument("names", nargs="+", metavar="NAME", help="e.g. hci/cotton (see lift data list)")
    q.add_argument("--dest", default="data/real", help="parent folder (default data/real)")
    q.add_argument("--mirror", default=None, help="base URL of a mirror laid out as ../shared/data/real/")
    q.add_argument("--timeout", type=float, default=60.0, help="seconds without data before giving up")
    q.add_argument("--quiet", action="store_true", help="no per-file lines")
    q.set_defaults(func=run_fetch)

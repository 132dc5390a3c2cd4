"""`lift generate SCENE --out DIR` (one synthetic sequence) and `lift generate-suite --out DIR`."""

from __future__ import annotations


def _list() -> str:
    from ..synthetic import PRESETS, SUITE
    from ..synthetic.generate import MOTION_PRESETS
    from ..synthetic.materials import OBJECT_MATERIALS
    from ..synthetic.motion import MOTION_HELP
    from ..synthetic.objects import OBJECTS

    lines = ["scenes are OBJECT_MATERIAL_MOTION:",
             f"  objects:   {', '.join(sorted(OBJECTS))}",
             f"  materials: {', '.join(OBJECT_MATERIALS)}",
             "  motions:"]
    lines += [f"    {k:8s} {v}" for k, v in sorted(MOTION_HELP.items())]
    lines.append("presets: " + "; ".join(f"{k}: {v['size'][0]}x{v['size'][1]}, {v['views'][0]}x{v['views'][1]} views, "
                                         f"{v['frames']} frames" for k, v in PRESETS.items()))
    lines.append("  the default preset's exceptions: " + "; ".join(
        f"{m}: {v['size'][0]}x{v['size'][1]}, {v['frames']} frames" for m, v in MOTION_PRESETS.items()))
    lines.append("  any view grid (--views S T; the centre view is S // 2, T // 2) and spacing (--baseline for "
                 "the columns, --y-spacing for the rows, metres)")
    lines.append("the named suite (lift generate-suite):")
    lines += [f"  {n}" for n in SUITE]
    return "\n".join(lines)


def parse_frames(text: str, option: str) -> tuple[int, ...]:
    """'5-7,10' → (5, 6, 7, 10); a clear error naming the option for anything else."""
    from ..errors import LiftDataError

    out: list[int] = []
    for part in str(text).split(","):
        a, sep, b = part.strip().partition("-")
        try:
            lo, hi = int(a), int(b) if sep else int(a)
        except ValueError:
            raise LiftDataError(f"{option} takes frame numbers and ranges such as 5-7,10; got {text!r}") from None
        if hi < lo:
            raise LiftDataError(f"{option}: range {part.strip()!r} runs backwards")
        out += range(lo, hi + 1)
    return tuple(out)


def run_generate(args) -> int:
    import time

    from ..errors import LiftDataError
    from ..synthetic import SequenceSpec, generate_sequence

    if args.list:
        print(_list())
        return 0
    if not args.scene or not args.out:
        raise LiftDataError("give a SCENE and --out DIR (or --list)")
    spec = SequenceSpec.preset(args.scene, args.preset, size=args.size, frames=args.frames, views=args.views,
                               seed=args.seed, baseline=args.baseline, y_spacing=args.y_spacing,
                               hidden=parse_frames(args.hide, "--hide") if args.hide else None)
    from ..progress import TqdmProgress
    from .progress import say

    t0 = time.perf_counter()
    bars = TqdmProgress(f"generate {spec.scene}", quiet=args.quiet)  # a set-up spinner, then the frames
    made = []

    def progress(event):
        if event.stage == "render":
            made.append(event.done)
        bars(event)

    try:
        st = generate_sequence(spec, args.out, overwrite=args.overwrite, progress=progress)
    finally:
        bars.close()
    sm = st["summary"]
    what = "wrote" if made else "already complete (reused; --overwrite regenerates):"
    by, bx = spec.spacing
    rig = f"{1000 * bx:g} mm" + ("" if by == bx else f" x {1000 * by:g} mm (columns x rows)")
    say(f"{what} {args.out}: {spec.frames} frames of {spec.views[0]}x{spec.views[1]} views ({rig} apart) at "
        f"{spec.size[0]}x{spec.size[1]} in {time.perf_counter() - t0:.1f} s; object {sm['width_px_median']:.0f} px "
        f"wide (median); sensor depth valid on {100 * (sm['sensor_valid_on_object_mean'] or 0):.0f} % of the object")
    return 0


def register(sub) -> None:
    from .progress import add_quiet_argument

    p = sub.add_parser("generate", help="render a synthetic LiFT sequence with ground truth (lift generate --list)")
    p.add_argument("scene", nargs="?", help="OBJECT_MATERIAL_MOTION, e.g. box_shiny_slide")
    p.add_argument("--out", help="output folder")
    p.add_argument("--list", action="store_true", help="list objects, materials, motions and the suite")
    p.add_argument("--preset", default="default", choices=["default", "tiny"])
    p.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), default=None, help="pixels per view")
    p.add_argument("--frames", type=int, default=None)
    p.add_argument("--views", type=int, nargs=2, metavar=("S", "T"), default=None,
                   help="view grid: S rows, T columns, any counts (default 9 9; the centre view is S//2, T//2)")
    p.add_argument("--baseline", type=float, default=None, metavar="METRES",
                   help="spacing of neighbouring view columns, metres (default 0.005)")
    p.add_argument("--y-spacing", type=float, default=None, metavar="METRES",
                   help="spacing of neighbouring view rows, metres (default: the --baseline)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hide", metavar="FRAMES", default=None,
                   help="frames in which the object is out of sight, e.g. 5-7 (rendered without it, masks empty; "
                        "the tracker should mark them lost and pick the object up again)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace what OUT holds completely (without it, a folder with other settings is refused; "
                        "one with this exact spec is reused)")
    add_quiet_argument(p)
    p.set_defaults(func=run_generate)

    from ..synthetic import suite

    q = sub.add_parser("generate-suite", help="render the named synthetic suite (see lift generate --list)")
    suite.add_arguments(q)
    q.set_defaults(func=suite.run)

"""`make demo`: the main job on an embedded default (nothing downloaded, nothing outside the repo).

Today: build a small procedural light-field sequence in code, print its `lift info`, evaluate a
trivial constant-pose "tracker" against its ground truth (to show the metrics), and render the
explorer notebook's figures to reports/demo/.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lift_nb.demo")
    ap.add_argument("--data", default=str(ROOT / "data" / "demo" / "procedural_box"))
    ap.add_argument("--out", default=str(ROOT / "reports" / "demo"))
    args = ap.parse_args(argv)

    import numpy as np

    from .cli.cmd_eval import evaluate_sequence, format_metrics
    from .cli.cmd_info import describe, format_info
    from .io.results import write_poses
    from .procedural import write_procedural_sequence

    t0 = time.time()
    seq_dir = Path(args.data)
    if not (seq_dir / "metadata.json").is_file():
        print(f"building a procedural 9x9 light-field sequence in {seq_dir} ...")
        write_procedural_sequence(seq_dir, n_frames=4)
    print(format_info(describe(seq_dir)))

    from .io import LiftSequence

    seq = LiftSequence(seq_dir)
    out = Path(args.out)
    still = np.repeat(seq.obj_to_cam[:1], len(seq), axis=0)  # a tracker that never moves: a floor
    write_poses(out / "constant_pose", still)
    print("\nmetrics of a constant-pose baseline (the floor every tracker must beat):")
    print(format_metrics(evaluate_sequence(seq_dir, out / "constant_pose" / "poses.npy")))

    import papermill

    nb = ROOT / "notebooks" / "00_lightfield_explorer.ipynb"
    papermill.execute_notebook(str(nb), str(out / nb.name),
                               parameters={"smoke": False, "path": str(seq_dir), "out_dir": str(out / "explorer")},
                               cwd=str(ROOT), kernel_name="python3", progress_bar=False)
    print(f"\nexplorer figures: {out / 'explorer'}  (executed notebook: {out / nb.name})")
    print(f"demo done in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What each departure from the paper buys: the paper's method at a CPU budget, then one departure at a time.

    python benchmarks/departures.py --suite data/synthetic [--out reports/departures] [--max-frames 8]
        [--sequences box_shiny_slide,jug_glossy_tilt,car_diffuse_throw] [--workers 2]

The rows, the reduced budget and the report are lift_nb.harness.departures (notebook 08 draws the
CSV). Each (row, sequence) is one resumable run folder under OUT/runs/<row>/<sequence>; the tables go
to OUT/../departures.md and OUT/departures.csv. Nothing is timed in tests; this is the measurement.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "LIFT_RENDER_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core per run; the runs go side by side

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lift_nb.harness.departures import SEQUENCES, collect, rows, run_departures, write_report  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--suite", default="data/synthetic")
    p.add_argument("--out", default="reports/departures")
    p.add_argument("--sequences", default=",".join(SEQUENCES))
    p.add_argument("--max-frames", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only-rows", default=None, help="row names separated by ';' (default: all)")
    p.add_argument("--report-only", action="store_true",
                   help="write the report from the runs that exist (rows not run yet show n/a)")
    args = p.parse_args(argv)
    suite, out = Path(args.suite), Path(args.out)
    seqs = [suite / s for s in args.sequences.split(",")]
    missing = [str(s) for s in seqs if not (s / "metadata.json").is_file()]
    if missing:
        print(f"missing sequences {missing}: run `make data` (or `lift generate NAME --out DIR`) first")
        return 2
    table, same = rows()
    if args.only_rows:
        wanted = {r.strip() for r in args.only_rows.split(";")}
        unknown = sorted(wanted - set(table))
        if unknown:
            print(f"unknown rows {unknown}; the rows are: {'; '.join(table)}")
            return 2
        table = {k: v for k, v in table.items() if k in wanted}
    if args.report_only:
        results, failures, seconds = collect(seqs, out, table, args.max_frames), [], 0.0
    else:
        results, failures, seconds = run_departures(seqs, out, table, args.max_frames, args.workers,
                                                    log=lambda s: print(s, flush=True))
    write_report(results, list(table), [s.name for s in seqs], out, args.max_frames, failures, seconds,
                 args.workers, same)
    print(f"wrote {out.parent / 'departures.md'} and {out / 'departures.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

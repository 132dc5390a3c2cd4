#!/usr/bin/env bash
# Every LiFT row of reports/bench/ on the synthetic suite, through the Dask engine (WORKERS local
# single-threaded workers); resumable: rerunning reuses every finished run and resumes the others.
#   benchmarks/bench_lift_suite.sh [SUITE=data/synthetic] [OUT=reports/bench]
# NOISE_SEEDS=3 (the default): every row of 1-4 over 3 noisy copies of each sequence (lift bench
# --noise-seeds, lift_nb.synthetic.perturb): mean ± std per row, judged beyond the spread by
# lift_targets.py. NOISE_SEEDS=0: each sequence once as stored (the quick path for development).
# 1. bench_sensor: lift (light field only, GT masks), its three ablations, lift+depth on the
#    simulated sensor, and the peers on the sensor;
# 2. bench_gt: lift+depth and the peers on exact depth;
# 3. no_masks/: lift on copies of the sequences without masks/ (--segmentation auto → lf-grabcut);
# 4. rig5x5/: lift on 5x5 versions of two sequences (generated into SUITE5 when missing);
# 5. drift/{keyframes,f2f}/: notebook 09's runs (keyframes against frame to frame) on the revisit
#    and long sequences, read by benchmarks/lift_targets.py --drift OUT/drift (once each: 41 and
#    100 frames, the longest runs of the bench).
set -euo pipefail
SUITE=${1:-data/synthetic}
OUT=${2:-reports/bench}
LIFT=${LIFT:-.venv/bin/lift}
PY=${PY:-.venv/bin/python}
WORKERS=${WORKERS:-2}
NOISE_SEEDS=${NOISE_SEEDS:-3}
SUITE5=${SUITE5:-data/synthetic_5x5}
PEERS=icp,colored-icp,rgbd-odometry,cv-odometry
ABLATIONS=lift-no-online-training,lift-no-sh-init,lift-icp-only
TRACKING=box_diffuse_slide,box_shiny_slide,car_diffuse_throw,car_shiny_throw,jug_glossy_tilt,jug_glossy_zmotion,teabox_diffuse_tilt,teabox_diffuse_rotate
RIG=box_diffuse_slide,jug_glossy_tilt
export OMP_NUM_THREADS=1 LIFT_RENDER_THREADS=1 NUMBA_NUM_THREADS=1
b() { "$LIFT" bench "$@" --quiet --workers "$WORKERS" --threads-per-task 1 --noise-seeds "$NOISE_SEEDS"; }
start=$(date +%s)

b "$SUITE" --methods "lift,lift-frame-to-frame,$ABLATIONS,lift+depth,$PEERS" --only "$TRACKING" --out "$OUT" --depth-source sensor
b "$SUITE" --methods "lift+depth,$PEERS" --only "$TRACKING" --out "$OUT" --depth-source gt

"$PY" - "$SUITE" "$OUT/no_masks/data" "$TRACKING" <<'EOF'
import sys
from lift_nb.io.copies import strip_ground_truth
suite, dst, names = sys.argv[1:]
for name in names.split(","):
    strip_ground_truth(f"{suite}/{name}", f"{dst}/{name}")
EOF
b "$OUT/no_masks/data" --methods lift --out "$OUT/no_masks" --depth-source sensor --segmentation auto

for name in ${RIG//,/ }; do
  "$LIFT" generate "$name" --out "$SUITE5/$name" --views 5 5 --quiet
done
b "$SUITE5" --methods lift --only "$RIG" --out "$OUT/rig5x5" --depth-source sensor

for name in box_diffuse_revisit box_shiny_revisit teabox_diffuse_long; do  # two processes: each setting
  for setting in keyframes f2f; do
    "$PY" - "$SUITE/$name" "$OUT/drift/$setting/$name" "$setting" <<'EOF' &
import sys
from lift_nb.harness.run import track_sequence
seq, folder, setting = sys.argv[1:]
extra = {"tracking.keyframes": False, "tracking.mode": "frame"} if setting == "f2f" else {}  # as notebook 09
track_sequence(seq, folder, "lift", {"preset": "fast", "points.source": "lightfield", "seed": 0, **extra},
               restart_on_change=True)
EOF
  done
  wait
done
echo "done in $(( $(date +%s) - start )) s; then: $PY benchmarks/lift_targets.py --bench $OUT --drift $OUT/drift"

#!/usr/bin/env bash
# The LiFT rows of reports/bench/: lift and its three ablations on the synthetic suite (light field
# only, peers on sensor depth), and lift on exact depth (--depth sensor --depth-source gt), split into
# LANES parallel single-threaded processes by sequence; then one `lift bench` per setting rebuilds the
# tables from the finished runs (nothing is recomputed). Rerunning resumes where a run stopped.
#   benchmarks/bench_lift_suite.sh [SUITE=data/synthetic] [OUT=reports/bench]
set -euo pipefail
SUITE=${1:-data/synthetic}
OUT=${2:-reports/bench}
LIFT=${LIFT:-.venv/bin/lift}
PEERS=icp,colored-icp,rgbd-odometry,cv-odometry
ABLATIONS=lift-no-online-training,lift-no-sh-init,lift-icp-only
export OMP_NUM_THREADS=1 LIFT_RENDER_THREADS=1 NUMBA_NUM_THREADS=1
LANE_A=${LANE_A:-box_diffuse_slide,jug_glossy_tilt,teabox_diffuse_tilt,car_diffuse_throw}
LANE_B=${LANE_B:-box_shiny_slide,jug_glossy_zmotion,teabox_diffuse_rotate,car_shiny_throw}

lane() {  # one lane: every LiFT variant on its sequences, the main method first
  local seqs=$1
  "$LIFT" bench "$SUITE" --methods lift --only "$seqs" --out "$OUT" --depth-source sensor
  "$LIFT" bench "$SUITE" --methods "$ABLATIONS" --only "$seqs" --out "$OUT" --depth-source sensor
  "$LIFT" bench "$SUITE" --methods lift --depth sensor --only "$seqs" --out "$OUT" --depth-source gt
}
start=$(date +%s)
lane "$LANE_A" > "$OUT/lane_a.log" 2>&1 &
lane "$LANE_B" > "$OUT/lane_b.log" 2>&1 &
wait
echo "lanes done in $(( $(date +%s) - start )) s"
"$LIFT" bench "$SUITE" --methods "lift,$ABLATIONS,$PEERS" --out "$OUT" --depth-source sensor > /dev/null
"$LIFT" bench "$SUITE" --methods "lift,$PEERS" --depth sensor --out "$OUT" --depth-source gt > /dev/null
echo "tables: $OUT/bench_sensor.md $OUT/bench_gt.md"

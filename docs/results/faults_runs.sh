#!/bin/bash
# The fault sweep: every fault at three rates on the three tasks, 13 seeds each,
# beside the same seeds without faults. Each task runs at its best hand-made
# schedule (transit 4x; the rest: latch 2.5x, fixture and shirt 1.5x) with the
# whole chain on. Resumable: rerun and only the missing episodes run.
#   RUNS=/path/to/runs bash docs/results/faults_runs.sh [FAULT ...]
# then: python3 -m rtvla.analysis.fault_table $RUNS/*/* --out docs/results/faults_sweep.csv
set -euo pipefail
RUNS=${RUNS:-runs/faults}
JOBS=${JOBS:-2}
SEEDS=0-12
# executor.deadline 3 s (default 0.5 s): long enough for the pause to ride out the stalls (0.5-2 s) and
# silences; with the default a stall over 0.5 s ends the episode as a policy timeout.
CHAIN="retimer: {method: accel_sqp}, command: {kind: mpc}, policy: {compensate_delays: true}, speed: {transit_factor: 4.0}, executor: {deadline: 3.0}"
declare -A SPEED=([latch]=2.5 [fixture]=1.5 [shirt]=1.5)
declare -A RATES=(
  [camera_drop]=0.2,0.5,0.9            # per frame (below 0.5 nothing changes: docs/results/faults_sweep.md)
  [camera_freeze]=0.2,0.5,0.9          # per frame
  [reading_drop]=0.1,0.5,0.9           # per servo tick
  [reading_stale]=0.1,0.5,0.9          # per servo tick
  [effort_saturation]=0.05,0.2,0.5    # windows per second
  [inference_stall]=0.01,0.05,0.2     # per request
  [server_silence]=0.02,0.05,0.1       # windows per second (each 0.5-2 s)
  [malformed_chunk]=0.05,0.2,0.5      # per answer
  [mpc_failure]=0.01,0.1,0.5          # per servo tick
)
FAULTS=("$@")
[ ${#FAULTS[@]} -eq 0 ] && FAULTS=(none camera_drop camera_freeze reading_drop reading_stale effort_saturation
                                     inference_stall server_silence malformed_chunk mpc_failure)
for fault in "${FAULTS[@]}"; do
  for task in latch fixture shirt; do
    grid=()
    [ "$fault" != none ] && grid=(--grid "faults.$fault.rate=${RATES[$fault]}")
    rtvla sweep --task $task --speeds ${SPEED[$task]} --seeds $SEEDS --plant lag --jobs $JOBS --quiet \
          "${grid[@]}" --set "{$CHAIN}" --out "$RUNS/$fault/$task"
  done
done

set -e
# rtvla on PATH; then the table: per response, task and rate (docs/results/faults_mpc_failure_response_lag_3.csv, from the episodes.parquet files)
CHAIN="retimer: {method: accel_sqp}, policy: {compensate_delays: true}, speed: {transit_factor: 4.0}"
declare -A SPEED=([latch]=2.5 [fixture]=1.5 [shirt]=1.5)
for resp in brake plan; do for task in latch fixture shirt; do
rtvla sweep --task $task --speeds ${SPEED[$task]} --seeds 0,1,2 --plant lag --jobs 1 --quiet --grid faults.mpc_failure.rate=0,0.01,0.1,0.5 --set "{$CHAIN, command: {kind: mpc, on_mpc_failure: $resp}}" --out ${RUNS:-runs/faults_mpc_response}/$resp/$task
done; done

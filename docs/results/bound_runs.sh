#!/bin/bash
# The upper-bound analysis's experiments (docs/results/README.md, "How fast can it go").
# Every table and figure of that section was written by the commands below, run
# one at a time on the 2-core VM (20 December 2026) with RUNS=/work/runs-bound.
set -e
RUNS=${RUNS:-runs/bound}
mkdir -p $RUNS/runs
CHAIN='retimer: {method: accel_sqp}, command: {kind: mpc}, policy: {compensate_delays: true}'

# 1. Single runs: the best adapter there is (the hand-made two-factor schedule:
#    transit 4x, the rest 2x; shirt 1.5x, since its sleeve folds fail at 2x) and
#    uniform 1x and 2x, post-processing on, LagPlant, seeds 0-2.
for seed in 0 1 2; do
  for task in latch fixture shirt; do
    rtvla simulate --scenario $task --quiet --set "{plant: {kind: lag}, $CHAIN, speed: {factor: 2.0, transit_factor: 4.0}, seed: $seed}" --out $RUNS/runs/${task}_best_s$seed
    rtvla simulate --scenario $task --quiet --set "{plant: {kind: lag}, $CHAIN, speed: {factor: 1.0}, seed: $seed}" --out $RUNS/runs/${task}_u1_s$seed
    rtvla simulate --scenario $task --quiet --set "{plant: {kind: lag}, $CHAIN, speed: {factor: 2.0}, seed: $seed}" --out $RUNS/runs/${task}_u2_s$seed
  done
  rtvla simulate --scenario shirt --quiet --set "{plant: {kind: lag}, $CHAIN, speed: {factor: 1.5, transit_factor: 4.0}, seed: $seed}" --out $RUNS/runs/shirt_best15_s$seed
done

# 2. What-if reruns of the best runs (seed 0): joint velocity and acceleration limits x1.5
#    (retimer and MPC), every delay x0.5 (and the client's latency estimate), dt_min 8 -> 5.33 ms.
LIM='retimer: {method: accel_sqp, v_max: [4.71, 4.71, 4.71, 9.42, 9.42, 9.42], a_max: [45.0, 45.0, 45.0, 90.0, 90.0, 90.0]}, command: {kind: mpc, velocity_limit: [4.71, 4.71, 4.71, 9.42, 9.42, 9.42], acceleration_limit: [120.0, 120.0, 120.0, 300.0, 300.0, 300.0]}, policy: {compensate_delays: true}'
DEL='delays: {t_camera: 0.0275, t_readout: 0.0165, t_proprio: 0.025}, policy: {compensate_delays: true, latency: {mean: 0.025, spread: 0.005}}, executor: {predicted_latency: 0.035}, retimer: {method: accel_sqp}, command: {kind: mpc}'
DT='retimer: {method: accel_sqp, dt_min: 0.00533}, command: {kind: mpc}, policy: {compensate_delays: true}'
for w in "lim15:$LIM" "del05:$DEL" "dtmin:$DT"; do
  name=${w%%:*}; set_=${w#*:}
  for task in latch fixture; do
    rtvla simulate --scenario $task --quiet --set "{plant: {kind: lag}, $set_, speed: {factor: 2.0, transit_factor: 4.0}, seed: 0}" --out $RUNS/runs/${task}_best_${name}_s0
  done
  rtvla simulate --scenario shirt --quiet --set "{plant: {kind: lag}, $set_, speed: {factor: 1.5, transit_factor: 4.0}, seed: 0}" --out $RUNS/runs/shirt_best15_${name}_s0
done

# 3. Tables from the runs (and the closed form alone).
python3 -m rtvla.analysis.bound.study kinds --set "{$CHAIN}" --out docs/results/bound_kind_limits.csv
R=$RUNS/runs
python3 -m rtvla.analysis.bound.study whatif $R/latch_best_s0=$R/latch_best_lim15_s0 $R/latch_best_s0=$R/latch_best_del05_s0 \
  $R/latch_best_s0=$R/latch_best_dtmin_s0 $R/fixture_best_s0=$R/fixture_best_lim15_s0 $R/fixture_best_s0=$R/fixture_best_del05_s0 \
  $R/fixture_best_s0=$R/fixture_best_dtmin_s0 $R/shirt_best15_s0=$R/shirt_best15_lim15_s0 $R/shirt_best15_s0=$R/shirt_best15_del05_s0 \
  $R/shirt_best15_s0=$R/shirt_best15_dtmin_s0 --out docs/results/bound_whatif.csv
python3 -m rtvla.analysis.bound.study shares $R/latch_best_s{0,1,2} $R/latch_u1_s{0,1,2} $R/latch_u2_s{0,1,2} \
  $R/fixture_best_s{0,1,2} $R/fixture_u1_s{0,1,2} $R/fixture_u2_s{0,1,2} $R/shirt_best15_s{0,1,2} $R/shirt_best_s{0,1,2} \
  $R/shirt_u1_s{0,1,2} $R/shirt_u2_s{0,1,2} --out docs/results/bound_shares.csv
python3 -m rtvla.analysis.bound.trajcompare $R/shirt_best15_s0 --out docs/figures/postprocessing_before_after_shirt.png
for task in latch_best shirt_best15 fixture_best; do rtvla bound $R/${task}_s0 --out docs/figures/bound_${task}_s0; done

# 4. Sweeps: delay vs max speed (uniform speed factors, post-processing on).
rtvla sweep --task all --speeds 1.5,2,2.5,3 --delay-scale 0.5,1,2 --episodes 6 --plant lag --jobs 1 --quiet \
  --set "{$CHAIN}" --out $RUNS/delay_speed
python3 -m rtvla.analysis.bound.sweep_figures delay-speed $RUNS/delay_speed --out docs/figures/delay_vs_max_speed.png \
  --table docs/results/bound_delay_speed.csv --runs $R/latch_u1_s0 $R/fixture_u1_s0 $R/shirt_u1_s0

# 5. Sweeps: executor modes over inference latency at 1x (the client's estimate = latency + 20 ms),
#    task by task, seed 0 (what the time left allowed).
for task in latch fixture shirt; do
  for lat in 0.0 0.2 0.45; do
    pred=$(python3 -c "print($lat + 0.02)")
    rtvla sweep --task $task --speeds 1 --modes sync,naive,rtc --seeds 0 --plant lag --jobs 1 --quiet \
      --set "{retimer: {method: accel_sqp}, command: {kind: mpc}, policy: {compensate_delays: true, latency: {mean: $lat, spread: 0.0}}, executor: {predicted_latency: $pred}}" \
      --out $RUNS/modes_lat$lat
  done
done
python3 -m rtvla.analysis.bound.sweep_figures modes $RUNS/modes_lat0.0 $RUNS/modes_lat0.2 $RUNS/modes_lat0.45 \
  --out docs/figures/modes_over_latency.png --table docs/results/bound_modes_latency.csv

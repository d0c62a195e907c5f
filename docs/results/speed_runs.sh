#!/bin/bash
# The throttle-trained speed models and their tables (docs/results/speed_learning.md).
# Run one process at a time on the 2-core VM (20 December 2026) in RUNS=/work/runs-speed2,
# which also held copies of the first collections (collect_{latch,fixture,shirt}, made by an
# older tree with labels as run: --label-window 0) and of the first table's evaluation store
# (eval/, from /work/runs-speed-learn/eval: the uniform, schedule and failure-rate rows).
# Seeds: collection 10000+ (10000 + 1000 day + episode), tuning 20000-20004, held-out 0-19.
set -e
RUNS=${RUNS:-runs/speed}
cd $RUNS
mkdir -p models
CHAIN='retimer: {method: accel_sqp}, command: {kind: mpc}, policy: {compensate_delays: true}'

# 0. The first collections' day models predate SpeedMlp's feature mask: each got mask = ones
#    (every feature used: the function it computed; the converted day models reproduce the
#    stored base predictions of the next day's labels within 4e-6), then copied as
#    models/{latch,fixture,shirt}_day<d>.pt.

# 1. Collections with the look-ahead labels (--label-window 0.15, the default), all days trained on.
rtvla collect --task latch --days 6 --episodes 8 --out collect2_latch --quiet
rtvla collect --task shirt --days 6 --episodes 5 --out collect2_shirt --quiet
rtvla collect --task fixture --days 6 --episodes 6 --out collect2_fixture --quiet
for t in latch shirt fixture; do for d in 0 1 2 3 4 5; do cp collect2_$t/models/day$d.pt models/${t}2_day$d.pt; done; done
#    and one on the last 3 days only, 8 days
rtvla collect --task latch --days 8 --episodes 8 --train-days 3 --out collect3_latch --quiet
for d in 5 7; do cp collect3_latch/models/day$d.pt models/latch3_day$d.pt; done

# 2. Day 5's model retrained on days 3-5 only (speed_retrain), per task.
for t in latch shirt fixture; do
  python3 -m rtvla.analysis.speed_retrain collect2_$t --day 5 --train-days 3 --out models/${t}2r3_day5.pt
done

# 3. Label variants on the first latch collection (offline relabelling of its day 0-5 labels,
#    the day-5 fit of collect.py): look-ahead 0.15 s -> models/latch_day5_la015.pt, 0.45 s ->
#    models/latch_day5_lookahead.pt; and collect2_latch day 5 with the throttle-top labels
#    censored (regression.train(censored=...)) -> models/latch2c_day5.pt. Tuning seeds:
rtvla evaluate --task pick_and_latch --conditions learned:models/latch_day3.pt,learned:models/latch_day5.pt,learned:models/latch_day5_la015.pt,learned:models/latch_day5_lookahead.pt --seeds 20000-20004 --out tune --table tune/latch_a.csv --quiet
rtvla evaluate --task pick_and_latch --conditions learned:models/latch2_day5.pt,learned:models/latch2r3_day5.pt,learned:models/latch2c_day5.pt,schedule:4/2.5 --seeds 20000-20004 --out tune --table tune/latch_b.csv --quiet

# 4. Held-out rows (each resumes the store; the uniform, schedule and failure-rate rows were
#    already in eval/ from the first table).
FR=/work/runs-speed-learn/models   # the failure-rate models shipped until now (git show 8c756fc:models/speed/shipped/<task>.pt)
rtvla evaluate --task pick_and_latch --seeds 0-19 --out eval --table eval/table_pick_and_latch.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/2.5,learned:$FR/pick_and_latch.pt,learned:models/latch_day3.pt,learned:models/latch_day5.pt,learned:models/latch_day5_la015.pt,learned:models/latch2_day0.pt,learned:models/latch2_day1.pt,learned:models/latch2_day2.pt,learned:models/latch2_day3.pt,learned:models/latch2_day4.pt,learned:models/latch2_day5.pt,learned:models/latch2r3_day5.pt,learned:models/latch3_day5.pt,learned:models/latch3_day7.pt
rtvla evaluate --task place_into_fixture --seeds 0-19 --out eval --table eval/table_place_into_fixture.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/1.5,learned:$FR/place_into_fixture.pt,learned:models/fixture_day3.pt,learned:models/fixture2_day0.pt,learned:models/fixture2_day1.pt,learned:models/fixture2_day2.pt,learned:models/fixture2_day3.pt,learned:models/fixture2_day4.pt,learned:models/fixture2_day5.pt,learned:models/fixture2r3_day5.pt
rtvla evaluate --task shirt_folding --seeds 0-19 --out eval --table eval/table_shirt_folding.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/1.5,learned:$FR/shirt_folding.pt,learned:models/shirt_day3.pt,learned:models/shirt2_day0.pt,learned:models/shirt2_day1.pt,learned:models/shirt2_day2.pt,learned:models/shirt2_day3.pt,learned:models/shirt2_day4.pt,learned:models/shirt2_day5.pt,learned:models/shirt2r3_day5.pt
W=/path/to/rtvla   # the repository (docs/results, docs/figures)
python3 - <<'PY'   # the three tables as one
import pandas as pd
pd.concat([pd.read_csv(f"eval/table_{t}.csv") for t in ("pick_and_latch", "place_into_fixture", "shirt_folding")]).to_csv("speed_tasks_lag_20.csv", index=False)
PY
cp speed_tasks_lag_20.csv $W/docs/results/
python3 -m rtvla.analysis.speed_goal $W/docs/results/speed_tasks_lag_20.csv --out $W/docs/results/speed_goal_lag_20.csv
#    the reused stores, checked against today's tree on seed 0 (a fresh store):
rtvla evaluate --task pick_and_latch --conditions uniform:2,schedule:4/2.5 --seeds 0 --out check --table check/latch.csv --quiet

# 5. Bound analysis of the best learned models (seeds 0-2), and the learned-factor figure (seed 0).
M_latch=$PWD/models/latch3_day7.pt; M_fixture=$PWD/models/fixture2r3_day5.pt; M_shirt=$PWD/models/shirt2r3_day5.pt
for seed in 0 1 2; do
  for t in latch fixture shirt; do
    m=M_$t
    rtvla simulate --scenario $t --quiet --set "{plant: {kind: lag}, $CHAIN, speed: {kind: learned, model: ${!m}}, seed: $seed}" --out bound/${t}_learned_s$seed
  done
done
#    (latch's runs of the first best model, latch2r3_day5, are bound/latch_learned_s*; latch3_day7's bound/latch3_learned_s*)
python3 -m rtvla.analysis.bound.study shares bound/latch3_learned_s{0,1,2} bound/fixture_learned_s{0,1,2} bound/shirt_learned_s{0,1,2} --out $W/docs/results/bound_shares_learned.csv
rtvla bound bound/latch3_learned_s0 --out $W/docs/figures/bound_latch_learned_s0
rtvla bound bound/fixture_learned_s0 --out $W/docs/figures/bound_fixture_learned_s0
rtvla bound bound/shirt_learned_s0 --out $W/docs/figures/bound_shirt_learned_s0
python3 -m rtvla.analysis.speed_figures --episodes pick_and_latch=bound/latch3_learned_s0,place_into_fixture=bound/fixture_learned_s0,shirt_folding=bound/shirt_learned_s0 --table $W/docs/results/speed_tasks_lag_20.csv --out $W/docs/figures

# 6. Learning curves (each day's model alone on seeds 0-19: the evaluate tables of section 4).
#    the new collections' rows only (all days trained on), one table per task
for p in "latch pick_and_latch" "fixture place_into_fixture" "shirt shirt_folding"; do set -- $p
  python3 -c "import pandas as pd; t = pd.read_csv('eval/table_$2.csv'); t[t.condition.str.match(r'^learned:${1}2_day\\d+$')].to_csv('eval/curve_$1.csv', index=False)"
done
python3 -m rtvla.analysis.learning_curve_figure collect2_latch collect2_fixture collect2_shirt --eval eval/curve_latch.csv --eval eval/curve_fixture.csv --eval eval/curve_shirt.csv --out $W/docs/figures/learning_curve.png
python3 -m rtvla.analysis.learning_curve_figure collect2_latch --eval eval/curve_latch.csv --out $W/docs/figures/learning_curve_latch.png

# 7. Ablation of the best learned model (latch3_day7), seeds 0-4.
M=$M_latch
ablate() {  # the four sweeps on the seeds $1 (resumable)
  local S=$1
  rtvla sweep --task pick_and_latch --speeds 1 --seeds $S --plant lag --jobs 1 --quiet --out ablation3/no_retimer --set "{speed: {kind: learned, model: $M}, retimer: {method: uniform}, command: {kind: mpc}, policy: {compensate_delays: true}}"
  rtvla sweep --task pick_and_latch --speeds 1 --seeds $S --plant lag --jobs 1 --quiet --out ablation3/no_mpc --set "{speed: {kind: learned, model: $M}, retimer: {method: accel_sqp}, command: {kind: reference}, policy: {compensate_delays: true}}"
  rtvla sweep --task pick_and_latch --speeds 1 --seeds $S --plant lag --jobs 1 --quiet --out ablation3/no_compensation --set "{speed: {kind: learned, model: $M}, retimer: {method: accel_sqp}, command: {kind: mpc}, policy: {compensate_delays: false}}"
  rtvla sweep --task pick_and_latch --speeds 1 --modes naive --seeds $S --plant lag --jobs 1 --quiet --out ablation3/no_rtc --set "{speed: {kind: learned, model: $M}, $CHAIN}"
}
ablate 0,1,2,3,4
python3 -m rtvla.analysis.speed_ablation --task pick_and_latch --full eval/pick_and_latch/learned_latch3_day7 --seeds 0-4 \
  "without the retimer (uniform)=ablation3/no_retimer" "without the MPC (reference)=ablation3/no_mpc" \
  "without delay compensation=ablation3/no_compensation" "without real-time chunking (naive)=ablation3/no_rtc" \
  --out $W/docs/results/speed_ablation_learned_latch_lag_5.csv
#    (the same four sweeps of the first best model, latch2r3_day5, are ablation/*)

# 8. The best two rows on the MultibodyPlant arm, 20 seeds.
rtvla evaluate --task pick_and_latch --plant arm --conditions schedule:4/2.5,learned:models/latch2r3_day5.pt,learned:models/latch3_day7.pt --seeds 0-19 --out eval_arm --table eval_arm/latch.csv --quiet
rtvla evaluate --task shirt_folding --plant arm --conditions schedule:4/1.5,learned:models/shirt2r3_day5.pt --seeds 0-19 --out eval_arm --table eval_arm/shirt.csv --quiet
rtvla evaluate --task place_into_fixture --plant arm --conditions schedule:4/1.5,learned:models/fixture2r3_day5.pt --seeds 0-19 --out eval_arm --table eval_arm/fixture.csv --quiet

# 9. Towards 100 seeds: the schedule and the best learned model, 20 seeds at a time (stopped at the
#    deadline in the 0-99 step; finished, with every other row, by section 12).
for s in 0-39 0-59 0-99; do
  rtvla evaluate --task pick_and_latch --conditions schedule:4/2.5,learned:models/latch3_day7.pt --seeds $s --out eval --table eval/s100_latch.csv --quiet
  rtvla evaluate --task shirt_folding --conditions schedule:4/1.5,learned:models/shirt2r3_day5.pt --seeds $s --out eval --table eval/s100_shirt.csv --quiet
  rtvla evaluate --task place_into_fixture --conditions schedule:4/1.5,learned:models/fixture2r3_day5.pt --seeds $s --out eval --table eval/s100_fixture.csv --quiet
done

# 10. The finer schedule grid (transit 4x, the rest 1.5-3x in steps of 0.25) on training seeds 10000-10009.
G=schedule:4/1.5,schedule:4/1.75,schedule:4/2,schedule:4/2.25,schedule:4/2.5,schedule:4/2.75,schedule:4/3
for t in pick_and_latch place_into_fixture shirt_folding; do
  rtvla evaluate --task $t --seeds 10000-10009 --out grid --table grid/grid_$t.csv --quiet --jobs 1 --conditions $G
done
python3 -c "import pandas as pd; pd.concat([pd.read_csv(f'grid/grid_{t}.csv') for t in ('pick_and_latch', 'place_into_fixture', 'shirt_folding')]).to_csv('speed_schedule_grid_lag_10.csv', index=False)"
cp speed_schedule_grid_lag_10.csv $W/docs/results/

# 11. Two more collections with the last-three-days rule of collect3_latch, 10 days (their day models chosen
#     on the tuning seeds 20000-20009).
rtvla collect --task shirt --days 10 --episodes 8 --train-days 3 --out collect3_shirt --quiet
rtvla collect --task fixture --days 10 --episodes 8 --train-days 3 --out collect3_fixture --quiet
for t in shirt fixture; do for d in 0 1 2 3 4 5 6 7 8 9; do cp collect3_$t/models/day$d.pt models/${t}3_day$d.pt; done; done
for d in 0 1 2 3 4 6; do cp collect3_latch/models/day$d.pt models/latch3_day$d.pt; done
rtvla evaluate --task shirt_folding --seeds 20000-20009 --out tune --table tune/shirt3.csv --quiet --jobs 1 --conditions learned:models/shirt2r3_day5.pt,learned:models/shirt3_day5.pt,learned:models/shirt3_day7.pt,learned:models/shirt3_day9.pt,learned:models/shirt3_day6.pt,learned:models/shirt3_day8.pt
rtvla evaluate --task place_into_fixture --seeds 20000-20009 --out tune --table tune/fixture3.csv --quiet --jobs 1 --conditions learned:models/fixture2r3_day5.pt,learned:models/fixture3_day5.pt,learned:models/fixture3_day7.pt,learned:models/fixture3_day9.pt,learned:models/fixture3_day6.pt,learned:models/fixture3_day8.pt
python3 -c "import pandas as pd; pd.concat([pd.read_csv('tune/shirt3.csv'), pd.read_csv('tune/fixture3.csv')]).to_csv('speed_tuning_collect3_10.csv', index=False)"
cp speed_tuning_collect3_10.csv $W/docs/results/

# 12. The table on the held-out seeds 0-99 (resumes the store of section 4; in the runs these were several
#     evaluate calls over the same store, each condition's episodes run once).
FR=/work/runs-speed-learn/models
days() { for d in "${@:2}"; do printf "learned:models/$1_day$d.pt,"; done; }
ev() { local t=$1 out=$2; shift 2; local c; c=$(IFS=,; echo "$*"); c=${c//,,/,}
  rtvla evaluate --task $t --seeds 0-99 --out eval --table eval/t100_$out.csv --quiet --jobs 1 --conditions ${c%,}; }
ev pick_and_latch latch uniform:1 uniform:2 uniform:3 schedule:4/2.5 learned:$FR/pick_and_latch.pt $(days latch3 0 1 2 3 4 5 6 7)
ev place_into_fixture fixture uniform:1 uniform:2 uniform:3 schedule:4/1.5 schedule:4/1.75 learned:$FR/place_into_fixture.pt learned:models/fixture2r3_day5.pt $(days fixture2 0 1 2 3 4 5)
ev shirt_folding shirt uniform:1 uniform:2 uniform:3 schedule:4/1.5 schedule:4/1.75 learned:$FR/shirt_folding.pt learned:models/shirt2r3_day5.pt $(days shirt3 0 1 2 3 4 5 6 7 8 9)
python3 -c "import pandas as pd; pd.concat([pd.read_csv(f'eval/t100_{t}.csv') for t in ('latch', 'fixture', 'shirt')]).to_csv('eval/t100.csv', index=False)"
cp eval/t100.csv $W/docs/results/speed_tasks_lag_100.csv
python3 -m rtvla.analysis.speed_goal $W/docs/results/speed_tasks_lag_100.csv --out $W/docs/results/speed_goal_lag_100.csv \
  --model pick_and_latch=learned:latch3_day7 --model place_into_fixture=learned:fixture2r3_day5 --model shirt_folding=learned:shirt2r3_day5
python3 -m rtvla.analysis.speed_goal $W/docs/results/speed_tasks_lag_100.csv --out $W/docs/results/speed_goal_lag_100_shirt3_day6.csv \
  --model pick_and_latch=learned:latch3_day7 --model place_into_fixture=learned:fixture2r3_day5 --model shirt_folding=learned:shirt3_day6
#    the learning curves of the three lineages on these seeds, and the cycle-time figure of the shipped models
for p in "latch3 pick_and_latch latch" "fixture2 place_into_fixture fixture" "shirt3 shirt_folding shirt"; do set -- $p
  python3 -c "import pandas as pd; t = pd.read_csv('eval/t100.csv'); t[t.condition.str.match(r'^learned:${1}_day\d+$')].to_csv('eval/curve100_$3.csv', index=False)"
done
python3 -m rtvla.analysis.learning_curve_figure collect3_latch collect2_fixture collect3_shirt --eval eval/curve100_latch.csv --eval eval/curve100_fixture.csv --eval eval/curve100_shirt.csv --out $W/docs/figures/learning_curve.png
python3 -m rtvla.analysis.speed_figures --table $W/docs/results/speed_tasks_lag_100.csv --out $W/docs/figures \
  --model pick_and_latch=learned:latch3_day7 --model place_into_fixture=learned:fixture2r3_day5 --model shirt_folding=learned:shirt2r3_day5
#    the arm rows of the finer grid's schedules (section 8 has the others)
rtvla evaluate --task shirt_folding --plant arm --conditions schedule:4/1.75 --seeds 0-19 --out eval_arm --table eval_arm/shirt_b.csv --quiet
rtvla evaluate --task place_into_fixture --plant arm --conditions schedule:4/1.75 --seeds 0-19 --out eval_arm --table eval_arm/fixture_b.csv --quiet

# 13. The ablation of section 7 on the table's 100 seeds (resumes ablation3/).
ablate 0-99
python3 -m rtvla.analysis.speed_ablation --task pick_and_latch --full eval/pick_and_latch/learned_latch3_day7 --seeds 0-99 \
  "without the retimer (uniform)=ablation3/no_retimer" "without the MPC (reference)=ablation3/no_mpc" \
  "without delay compensation=ablation3/no_compensation" "without real-time chunking (naive)=ablation3/no_rtc" \
  --out $W/docs/results/speed_ablation_learned_latch_lag_100.csv

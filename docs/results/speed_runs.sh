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
FR=/work/runs-speed-learn/models   # the shipped failure-rate models (same files as models/speed/shipped then)
rtvla evaluate --task pick_and_latch --seeds 0-19 --out eval --table eval/table_pick_and_latch.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/2.5,learned:$FR/pick_and_latch.pt,learned:models/latch_day3.pt,learned:models/latch_day5.pt,learned:models/latch_day5_la015.pt,learned:models/latch2_day0.pt,learned:models/latch2_day1.pt,learned:models/latch2_day2.pt,learned:models/latch2_day3.pt,learned:models/latch2_day4.pt,learned:models/latch2_day5.pt,learned:models/latch2r3_day5.pt,learned:models/latch3_day5.pt,learned:models/latch3_day7.pt
rtvla evaluate --task place_into_fixture --seeds 0-19 --out eval --table eval/table_place_into_fixture.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/1.5,learned:$FR/place_into_fixture.pt,learned:models/fixture_day3.pt,learned:models/fixture2_day0.pt,learned:models/fixture2_day1.pt,learned:models/fixture2_day2.pt,learned:models/fixture2_day3.pt,learned:models/fixture2_day4.pt,learned:models/fixture2_day5.pt,learned:models/fixture2r3_day5.pt
rtvla evaluate --task shirt_folding --seeds 0-19 --out eval --table eval/table_shirt_folding.csv --quiet --conditions \
  uniform:1,uniform:2,uniform:3,schedule:4/1.5,learned:$FR/shirt_folding.pt,learned:models/shirt_day3.pt,learned:models/shirt2_day0.pt,learned:models/shirt2_day1.pt,learned:models/shirt2_day2.pt,learned:models/shirt2_day3.pt,learned:models/shirt2_day4.pt,learned:models/shirt2_day5.pt,learned:models/shirt2r3_day5.pt
python3 -m rtvla.analysis.speed_goal eval/table_*.csv --out speed_goal.csv

# The pick_and_latch task (rtvla.models.tasks) on the MultibodyPlant arm at 1x, with the
# surrogate VLA and delay compensation (the paper's method); override
# speed.factor, command.kind, policy.compensate_delays to compare.
name: latch
duration: 200.0
task:
  name: pick_and_latch
policy:
  kind: surrogate
  compensate_delays: true

# The shirt_folding task (rtvla.models.tasks) on the MultibodyPlant arm at 1x, with the
# surrogate VLA and delay compensation (the paper's method); override
# speed.factor, command.kind, policy.compensate_delays to compare.
name: shirt
duration: 200.0
task:
  name: shirt_folding
policy:
  kind: surrogate
  compensate_delays: true

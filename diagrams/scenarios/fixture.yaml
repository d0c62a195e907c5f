# The place_into_fixture task (rtvla.models.tasks) on the MultibodyPlant arm at 1x, with the
# surrogate VLA and delay compensation (the paper's method); override
# speed.factor, command.kind, policy.compensate_delays to compare.
name: fixture
duration: 200.0
task:
  name: place_into_fixture
policy:
  kind: surrogate
  compensate_delays: true

# Three times the demonstration speed, uniform squeeze, command = reference:
# the baseline the MPC and the retimer are measured against.
name: fast3x
speed:
  factor: 3.0

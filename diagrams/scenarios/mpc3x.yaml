# Three times the demonstration speed with the lag-compensating MPC as the
# command stage: compare with fast3x (command = reference).
name: mpc3x
speed:
  factor: 3.0
command:
  kind: mpc

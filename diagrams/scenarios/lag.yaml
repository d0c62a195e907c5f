# The ideal first-order servo lag instead of the MultibodyPlant arm: the same
# ports and time constant, for fast timing studies.
name: lag
plant:
  kind: lag

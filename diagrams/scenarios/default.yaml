# The default scenario: the MultibodyPlant arm behind its PD servo, the
# paper's delays (docs/design.md, Reference figures), a scripted policy at demonstration speed.
name: default

# The default scenario: the MultibodyPlant arm behind its PD servo, the
# paper's delays (DESIGN §5), a scripted policy at demonstration speed.
name: default

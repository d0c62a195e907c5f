"""The arm: the MultibodyPlant arm behind its PD servo, the ideal first-order lag, and the servo effects."""

"""The task world: the monitor that judges the true world state."""

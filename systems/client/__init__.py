"""Client side (robot side): the chunk executor and the command stages (reference or lag-compensating MPC)."""

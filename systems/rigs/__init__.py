"""Calibration rigs: the LED strip, the sway rig and the sampled sine that the calibration films and logs come from."""

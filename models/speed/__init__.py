"""Learned speed adaptation: the features a speed model sees, the models
(failure-rate classifier, throttle regression) and their files."""

"""The roofline-style upper-bound analysis of a run (see ``rtvla bound``)."""

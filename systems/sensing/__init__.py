"""Sensing: the delayed camera and the delayed joint reading (what the devices report, and when)."""

"""Benchmarks of delayed_arm_sim (``make bench``); not part of the installed package."""

"""The reference y_r of assumption 1: core ``reference`` and node ``reference_node``."""

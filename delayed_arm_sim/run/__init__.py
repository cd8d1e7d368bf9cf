"""``delayed-arm run``: the lockstep experiment in-process, one process per node, or headless."""

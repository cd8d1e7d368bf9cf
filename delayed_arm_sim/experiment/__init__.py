"""Running, recording, replaying, reporting and benchmarking the experiment."""

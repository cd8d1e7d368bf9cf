"""Simulated time in integer nanoseconds: t_k = k · T_s exactly, never drifting."""

NS_PER_S = 1_000_000_000


def seconds_to_ns(t: float) -> int:
    """Seconds -> nearest integer nanoseconds."""
    return int(round(t * NS_PER_S))


def ns_to_seconds(t_ns: int) -> float:
    return t_ns / NS_PER_S

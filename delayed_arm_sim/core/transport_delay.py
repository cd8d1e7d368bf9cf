"""Transport delay of one topic, in simulated time (not in the paper; docs/NETWORK_DELAY.md).

A message stamped t_j (the j-th on its topic) is available to the receiver
from t_j + d(t_j) on, unless it is lost; at a sample time t_k the receiver
holds the newest available message (the largest stamp: with jitter a later
message can overtake an earlier one), before the first one an initial value.
Delays and losses are pure functions of (parameters, seed, j, t_j), drawn from
a counter-based generator (splitmix64 of the seed and j), so the relay node
and the compiled headless loop compute the same delays sharing no state.
Parameters are one float64 vector ``p`` (``PARAM_*``) and two seeds
(``parameter_vector``).
"""

from __future__ import annotations

import math

import numpy as np
from delayed_arm_sim.core.jit import njit

MODEL_NONE, MODEL_CONSTANT, MODEL_SINUSOID, MODEL_JITTER = 0, 1, 2, 3
MODELS = {"none": MODEL_NONE, "constant": MODEL_CONSTANT, "sinusoid": MODEL_SINUSOID,
          "jitter": MODEL_JITTER}

#: Indices into the parameter vector.
(PARAM_MODEL, PARAM_DELAY, PARAM_AMPLITUDE, PARAM_FREQUENCY, PARAM_PHASE, PARAM_OFFSET,
 PARAM_MAX, PARAM_JITTER_MIN, PARAM_JITTER_MAX, PARAM_LOSS, PARAM_HOLD_FIRST) = range(11)
N_PARAMS = 11

#: Release time of a lost message: never.
NEVER = np.iinfo(np.int64).max

_STREAM_JITTER = np.uint64(0x6A09E667F3BCC909)
_STREAM_LOSS = np.uint64(0xBB67AE8584CAA73B)


@njit
def splitmix64(x):
    """One output of Steele, Lea & Flood's SplitMix64 at counter x (uint64)."""
    z = x + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit
def uniform(seed, stream, j):
    """u ∈ [0, 1), a pure function of (seed, stream, j): the top 53 bits of
    splitmix64(splitmix64(seed ⊕ stream) + j)."""
    key = splitmix64(np.uint64(seed) ^ stream)
    bits = splitmix64(key + np.uint64(j)) >> np.uint64(11)
    return float(bits) * (1.0 / 9007199254740992.0)


@njit
def delay_seconds(p, jitter_seed, t, j):
    """d(t_j) in s of message j stamped t (s), by model:
    constant d; sinusoid clamp(offset + amplitude sin(frequency t + phase), 0, max)
    (as the plant's ϑ, docs/MODEL.md reading 1); jitter uniform on [min, max)."""
    model = int(p[PARAM_MODEL])
    if model == MODEL_CONSTANT:
        return p[PARAM_DELAY]
    if model == MODEL_SINUSOID:
        d = p[PARAM_OFFSET] + p[PARAM_AMPLITUDE] * math.sin(p[PARAM_FREQUENCY] * t
                                                            + p[PARAM_PHASE])
        return min(max(d, 0.0), p[PARAM_MAX])
    if model == MODEL_JITTER:
        lo, hi = p[PARAM_JITTER_MIN], p[PARAM_JITTER_MAX]
        return lo + (hi - lo) * uniform(jitter_seed, _STREAM_JITTER, j)
    return 0.0


@njit
def is_lost(p, loss_seed, j):
    """Whether message j is lost (never delivered): u(loss.seed, j) < loss.probability."""
    prob = p[PARAM_LOSS]
    return prob > 0.0 and uniform(loss_seed, _STREAM_LOSS, j) < prob


@njit
def release_ns(p, jitter_seed, loss_seed, t_ns, j):
    """t_j + d(t_j) in integer ns (d rounded to the ns), NEVER if lost."""
    if is_lost(p, loss_seed, j):
        return NEVER
    d = delay_seconds(p, jitter_seed, t_ns * 1e-9, j)
    return t_ns + np.int64(round(d * 1e9))


@njit
def max_delay_seconds(p):
    """The largest d any message can get under these parameters."""
    model = int(p[PARAM_MODEL])
    if model == MODEL_CONSTANT:
        return p[PARAM_DELAY]
    if model == MODEL_SINUSOID:
        return p[PARAM_MAX]
    if model == MODEL_JITTER:
        return p[PARAM_JITTER_MAX]
    return 0.0


# ---------------------------------------------------------------- the buffer
#
# A ring of the last ``capacity`` messages (their release times and payloads)
# and a small state vector [count (messages pushed), newest index held].
# ``capacity`` must exceed max_delay / (the smallest stamp spacing) + 1, so
# that a message leaves the ring only once it is available (``capacity_for``).

STATE_COUNT, STATE_HELD = 0, 1


def capacity_for(p, period_ns: int) -> int:
    """Ring slots for the largest delay of ``p`` at messages ``period_ns`` apart."""
    return int(math.ceil(max_delay_seconds(p) * 1e9 / period_ns)) + 2


def new_buffer(capacity: int, width: int):
    """(release, payload, state) arrays of an empty buffer."""
    return (np.full(capacity, NEVER, dtype=np.int64), np.zeros((capacity, width)),
            np.array([0, -1], dtype=np.int64))


@njit
def push(release, payload, state, release_at, values):
    """Store message j = state[count] (its release time and payload); returns j."""
    j = state[STATE_COUNT]
    slot = j % release.shape[0]
    release[slot] = release_at
    payload[slot, :] = values
    state[STATE_COUNT] = j + 1
    return j


@njit
def newest_available(release, payload, state, t_ns, held):
    """At sample time t_ns: copy into ``held`` the payload of the newest message
    with release ≤ t_ns, if newer than what ``held`` holds; returns its index j
    (−1: none yet, ``held`` keeps the initial value)."""
    capacity = release.shape[0]
    count = state[STATE_COUNT]
    current = state[STATE_HELD]
    lowest = max(current + 1, count - capacity)
    j = count - 1
    while j >= lowest:
        slot = j % capacity
        if release[slot] <= t_ns:
            held[:] = payload[slot, :]
            state[STATE_HELD] = j
            return j
        j -= 1
    return current


@njit
def relay_step(p, jitter_seed, loss_seed, release, payload, state, t_ns, values, held):
    """One sample of the relay: message j stamped t_ns carrying ``values`` is
    pushed, then ``held`` becomes the newest available at t_ns; returns its j.
    Before the first message, ``held`` is the initial value: the first message's
    payload if ``p[PARAM_HOLD_FIRST]`` (feedback: the sample of t_0), else what
    ``held`` was made with (commands: zero torque)."""
    j = state[STATE_COUNT]
    if j == 0 and p[PARAM_HOLD_FIRST] != 0.0:
        held[:] = values
    push(release, payload, state, release_ns(p, jitter_seed, loss_seed, t_ns, j), values)
    return newest_available(release, payload, state, t_ns, held)


def relay_arrays(config, period_ns: int, width: int):
    """(p, jitter_seed, loss_seed, release, payload, state, held) of a relay of
    ``width`` values per message, as ``relay_step`` takes them; for ``config``
    None a relay that is never stepped (the closed loop's placeholder)."""
    if config is None:
        p, js, ls = np.zeros(N_PARAMS), np.uint64(0), np.uint64(0)
        capacity = 1
    else:
        p, js, ls = parameter_vector(config)
        capacity = capacity_for(p, period_ns)
    return (p, js, ls, *new_buffer(capacity, width), np.zeros(width))


class TransportDelay:
    """The relay of one topic: ``sample(t_ns, values)`` returns what the
    receiver holds at t_ns (a view; copy it to keep it).  Before the first
    message arrives: the sample of t_0 (``config.initial`` first) or zeros."""

    def __init__(self, config, period_ns: int, width: int):
        (self.p, self.jitter_seed, self.loss_seed, self.release, self.payload, self.state,
         self.held) = relay_arrays(config, period_ns, width)
        # compile (or load from the cache) now, not on the first message
        relay_step(self.p, self.jitter_seed, self.loss_seed, self.release.copy(),
                   self.payload.copy(), self.state.copy(), 0, self.held.copy(),
                   self.held.copy())

    def sample(self, t_ns: int, values) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        relay_step(self.p, self.jitter_seed, self.loss_seed, self.release, self.payload,
                   self.state, t_ns, values, self.held)
        return self.held


def parameter_vector(config):
    """(p, jitter_seed, loss_seed) of a relay's ``params.Config``."""
    p = np.zeros(N_PARAMS)
    p[PARAM_MODEL] = MODELS[config.model]
    p[PARAM_DELAY] = config.delay
    p[PARAM_AMPLITUDE] = config.amplitude
    p[PARAM_FREQUENCY] = config.frequency
    p[PARAM_PHASE] = config.phase
    p[PARAM_OFFSET] = config.offset
    p[PARAM_MAX] = config.max
    p[PARAM_JITTER_MIN] = config.jitter_min
    p[PARAM_JITTER_MAX] = config.jitter_max
    p[PARAM_LOSS] = config.loss_probability
    p[PARAM_HOLD_FIRST] = 1.0 if config.initial == "first" else 0.0
    return p, np.uint64(config.jitter_seed), np.uint64(config.loss_seed)

"""Is a lockstep run's recording complete?  Checked at the end of every run
(``gaps``, against the loop's own counts) and by ``report`` on any bag
(``first_gap``, against what the bag itself and its run's end announce).

The loop's own counts fix what the bag must hold: a plant that took N steps
published ``/joint_states`` at t_k = k · T_s for k < N (and t_N if it stopped
before its duration, waiting for that command), the controller answered each
on ``/effort_command`` with the same stamp, ``/clock`` came every
``clock_every``-th sample and ``/controller/diagnostics`` every
``diagnostics_every``-th command.  Every stamp is compared, not only the
counts, so a gap is named by topic and missing stamps (a surplus, e.g. a
foreign message at a loop stamp, is named too).  Only log times are read.
"""

from __future__ import annotations

import json

import numpy as np

from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA
from delayed_arm_sim.core.params import ParameterError, experiment_configs, parameter_text_tree
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.interface.topics import (
    CLOCK,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_STATES,
    REFERENCE,
)

#: Stamps listed in a message at most.
SHOWN = 5


def recorded_stamps(bag_dir, topics) -> dict[str, np.ndarray]:
    """{topic: sorted log times, int64}, read with the project's bag reader (no
    deserialization); arrays, not Python containers, so that checking a long
    run costs 8 bytes per message."""
    from array import array

    from delayed_arm_sim.bag.reader import open_bag

    found = {topic: array("q") for topic in topics}
    for message in open_bag(bag_dir).messages(list(found)):
        found[message.topic].append(message.log_time_ns)
    return {topic: np.sort(np.frombuffer(times, dtype=np.int64)) for topic, times in found.items()}


def expected_stamps(tree: dict, steps: int) -> dict[str, np.ndarray]:
    """What a loop that completed ``steps`` commands must have recorded."""
    plant, _, controller = experiment_configs(tree)
    period = plant.control_period_ns
    finished = plant.steps is not None and steps >= plant.steps
    samples = np.arange(steps + (not finished), dtype=np.int64) * period
    commands = samples[:steps]
    return {
        JOINT_STATES: samples,
        EFFORT_COMMAND: commands,
        CLOCK: samples[::plant.clock_every],
        DIAGNOSTICS: commands[::controller.diagnostics_every],
    }


def _stamps_text(stamps) -> str:
    shown = ", ".join(f"{ns_to_seconds(int(t)):.4f}" for t in stamps[:SHOWN])
    more = f" and {len(stamps) - SHOWN} more" if len(stamps) > SHOWN else ""
    return f"{shown}{more} s"


def _surplus(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """The recorded stamps beyond one of each wanted one, sorted (repeats of a
    wanted stamp, and stamps not wanted at all, with their multiplicity)."""
    stamps, counts = np.unique(got, return_counts=True)
    keep = counts - np.isin(stamps, want)
    return np.repeat(stamps, keep)


def gaps(bag_dir, tree: dict, steps: int, finished: bool = True,
         recorded: dict | None = None) -> str | None:
    """One line naming what is missing (or extra) in the recording, or None.

    ``recorded``: {topic: log times} of what was written, when the writer has
    them (a headless bag is written from the run's arrays); otherwise they are
    read back from the bag.

    ``finished``: the plant completed its duration, so the bag must hold
    exactly the loop's messages.  Otherwise (a signal, a failure) the loop may
    have stopped between publishing a message and recording it, so only what
    lies before the last sample must be there.
    """
    expected = expected_stamps(tree, steps)
    if not finished:
        expected = {topic: stamps[:-1] for topic, stamps in expected.items()}
    if recorded is None:
        recorded = recorded_stamps(bag_dir, expected)
    problems = []
    for topic, want in expected.items():
        got = recorded[topic]
        missing = np.setdiff1d(want, got)
        if len(missing):
            problems.append(f"{topic} lacks {len(missing)} of {len(want)} messages "
                            f"(stamps {_stamps_text(missing)})")
        extra = _surplus(got, want) if finished else []
        if len(extra):
            problems.append(f"{topic} holds {len(extra)} messages the loop did not send "
                            f"(stamps {_stamps_text(extra)})")
    if not problems:
        return None
    return "the recording is incomplete: " + "; ".join(problems)


def first_gap(rec) -> str | None:
    """What ``report`` checks of any bag (a ``report.recording.Recording``): one
    line naming the first gap, or None.  Samples contiguous from t = 0 on the
    grid, a command for every sample (the last may be unanswered), a
    reference for every sample, a /clock for every ``clock_every``-th sample
    (when the bag's config gives /clock's rate), and as many messages per
    topic as the run's nodes announced at its end (a recorder's bag)."""
    period = rec.control_period_ns
    t = rec.t_ns
    if not len(t):
        return f"no {JOINT_STATES} sample"
    if t[0] != 0:
        return f"{JOINT_STATES} starts at t = {ns_to_seconds(int(t[0])):.4f} s, not 0"
    if period:
        off = np.flatnonzero(t != np.arange(len(t), dtype=np.int64) * period)
        if len(off):
            return (f"{JOINT_STATES} lacks t = {ns_to_seconds(int(off[0]) * period):.4f} s "
                    f"(the first gap)")
    unanswered = np.flatnonzero(~np.isin(t[:-1], rec.t_u_ns))
    if len(unanswered):
        return f"no {EFFORT_COMMAND} for t = {ns_to_seconds(int(t[unanswered[0]])):.4f} s"
    no_ref = np.flatnonzero(~np.all(np.isfinite(rec.y_r), axis=1))
    if len(no_ref):
        return f"no {REFERENCE} sample for t = {ns_to_seconds(int(t[no_ref[0]])):.4f} s"
    clock_every = _clock_every(rec.metadata, period)
    clocks = rec.topic_counts.get(CLOCK)
    # one /clock more than the samples make is whole: /clock k goes out before sample k
    if clock_every and clocks is not None and clocks < -(-len(t) // clock_every):
        return (f"{CLOCK} holds {clocks} messages, the {len(t)} samples make "
                f"{-(-len(t) // clock_every)}")
    for topic, n in announced(rec.metadata).items():
        got = rec.topic_counts.get(topic, 0)
        if got < n:
            return f"missed {n - got} of {n} {topic} (announced at the run's end)"
    return None


def announced(metadata: dict) -> dict[str, int]:
    """The counts the run's nodes announced at its end, as the recorder stored
    them ('delayed_arm_sim/run' record, ``announced``); {} if none."""
    try:
        return {str(k): int(v) for k, v in
                json.loads(metadata.get(RUN_METADATA, {}).get("announced") or "{}").items()}
    except (ValueError, TypeError, AttributeError):
        return {}


def _clock_every(metadata: dict, period) -> int | None:
    """Samples per /clock by the bag's config (plant.clock_rate), or None."""
    try:
        text = metadata[CONFIG_METADATA]["text"]
        tree = parameter_text_tree(text, "the bag's config")
        return experiment_configs(tree)[0].clock_every if period else None
    except (KeyError, TypeError, ParameterError):
        return None

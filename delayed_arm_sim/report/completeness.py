"""Is a lockstep run's recording complete?  Checked at the end of every run.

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

import numpy as np

from delayed_arm_sim.core.params import experiment_configs
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.interface.topics import CLOCK, DIAGNOSTICS, EFFORT_COMMAND, JOINT_STATES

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

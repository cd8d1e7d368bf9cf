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

from collections import Counter

from delayed_arm_sim.core.params import experiment_configs
from delayed_arm_sim.ros.interfaces import CLOCK, DIAGNOSTICS, EFFORT_COMMAND, JOINT_STATES

#: Stamps listed in a message at most.
SHOWN = 5


def recorded_stamps(bag_dir, topics) -> dict[str, Counter]:
    """{topic: Counter of log times} through the mcap library (no deserialization)."""
    from pathlib import Path

    from mcap.reader import make_reader

    found = {topic: Counter() for topic in topics}
    (mcap_path,) = Path(bag_dir).glob("*.mcap")
    with open(mcap_path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=list(found)):
            found[channel.topic][message.log_time] += 1
    return found


def expected_stamps(tree: dict, steps: int) -> dict[str, list[int]]:
    """What a loop that completed ``steps`` commands must have recorded."""
    plant, _, controller = experiment_configs(tree)
    period = plant.control_period_ns
    commands = [k * period for k in range(steps)]
    finished = plant.steps is not None and steps >= plant.steps
    samples = [k * period for k in range(steps + (not finished))]
    return {
        JOINT_STATES: samples,
        EFFORT_COMMAND: commands,
        CLOCK: [t for k, t in enumerate(samples) if k % plant.clock_every == 0],
        DIAGNOSTICS: [t for k, t in enumerate(commands)
                      if k % controller.diagnostics_every == 0],
    }


def _stamps_text(stamps: list[int]) -> str:
    shown = ", ".join(f"{t / 1e9:.4f}" for t in stamps[:SHOWN])
    more = f" and {len(stamps) - SHOWN} more" if len(stamps) > SHOWN else ""
    return f"{shown}{more} s"


def gaps(bag_dir, tree: dict, steps: int, finished: bool = True) -> str | None:
    """One line naming what is missing (or extra) in the recording, or None.

    ``finished``: the plant completed its duration, so the bag must hold
    exactly the loop's messages.  Otherwise (a signal, a failure) the loop may
    have stopped between publishing a message and recording it, so only what
    lies before the last sample must be there.
    """
    expected = expected_stamps(tree, steps)
    if not finished:
        expected = {topic: stamps[:-1] for topic, stamps in expected.items()}
    recorded = recorded_stamps(bag_dir, expected)
    problems = []
    for topic, stamps in expected.items():
        got = recorded[topic]
        want = Counter(stamps)
        missing = sorted((want - got).elements())
        if missing:
            problems.append(f"{topic} lacks {len(missing)} of {len(stamps)} messages "
                            f"(stamps {_stamps_text(missing)})")
        extra = sorted((got - want).elements()) if finished else []
        if extra:
            problems.append(f"{topic} holds {len(extra)} messages the loop did not send "
                            f"(stamps {_stamps_text(extra)})")
    if not problems:
        return None
    return "the recording is incomplete: " + "; ".join(problems)

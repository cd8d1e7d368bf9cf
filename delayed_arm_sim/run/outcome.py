"""What every way of driving the loop (in-process, ``--processes``,
``--headless``) hands back to ``run``, and the one-line error they raise."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from delayed_arm_sim.core.params import experiment_configs

INTERRUPTED = "interrupted; the bag holds what was recorded"
INTERRUPTED_NO_BAG = "interrupted before the recorder had started; no bag was written"


@dataclass
class LoopOutcome:
    exit_code: int                     # 0 done, 1 failed (divergence, timeout), 130 interrupted
    error: str | None = None
    steps: int | None = None           # commands the plant took, when known
    metrics: dict | None = None        # already computed (run --headless --no-bag)


def interrupted_text(bag_dir: Path) -> str:
    """What an interrupted run says, depending on whether a bag exists."""
    if Path(bag_dir).is_dir() and any(Path(bag_dir).glob("*.mcap")):
        return INTERRUPTED
    return INTERRUPTED_NO_BAG


class RunError(RuntimeError):
    """A run that could not be carried out; its text is one line."""


def planned_steps(tree) -> int:
    """Control periods in the run: duration / T_s."""
    return experiment_configs(tree)[0].steps

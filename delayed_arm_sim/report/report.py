"""``delayed-arm report BAG``: metrics.json and the figures, from a bag alone.

``report(bag_dir, out_dir)`` reads the bag, writes ``metrics.json`` and the
four PNGs of ``figures`` into out_dir (default: the bag directory) and returns
the metrics.  ``main_from_args`` is the subcommand: a bag that is missing,
truncated, not a bag, or lacks a needed topic gives one line on stderr and
exit status 1.
"""

from __future__ import annotations

import sys
from pathlib import Path

from delayed_arm_sim.bag.reader import BagError
from delayed_arm_sim.report.completeness import first_gap
from delayed_arm_sim.report.figures import write_figures
from delayed_arm_sim.report.metrics import METRICS_FILE, compute_metrics, write_metrics
from delayed_arm_sim.report.recording import SeriesError, load_recording

PROG = "delayed-arm report"


class ReportError(ValueError):
    """The report cannot be made; the text is one line."""


def default_out_dir(bag_dir) -> Path:
    """The bag directory itself (or the directory of a bare .mcap file)."""
    path = Path(bag_dir)
    return path.parent if path.is_file() else path


def report(bag_dir, out_dir=None, *, recover: bool = False,
           allow_incomplete: bool = False) -> dict:
    """Read a bag, write metrics.json and the figures; the metrics.

    Raises ``BagError`` (unreadable bag), ``SeriesError`` (content that does
    not fit, e.g. a missing topic) or ``ReportError`` (output not writable),
    each with a one-line text.  With ``recover`` a truncated bag is reported
    from the messages its complete chunks hold (metrics: ``truncated`` true).
    A bag with a gap (``completeness.first_gap``) is refused (``ReportError``)
    unless ``allow_incomplete`` or ``recover``: then metrics.json names the gap
    (``incomplete``) and every figure's title the span it shows.
    """
    recording = load_recording(bag_dir, recover=recover)
    gap = first_gap(recording)
    if gap and not (allow_incomplete or recover):
        raise ReportError(f"{bag_dir}: the recording is incomplete: {gap} "
                          f"(--allow-incomplete reports it anyway)")
    out = Path(default_out_dir(bag_dir) if out_dir is None else out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        metrics = compute_metrics(recording)
        if gap:
            metrics["incomplete"] = gap
        write_metrics(out / METRICS_FILE, metrics)
        write_figures(recording, out, gap)
    except OSError as err:
        raise ReportError(f"cannot write report into {err.filename or out}: "
                          f"{err.strerror or type(err).__name__}") from None
    return metrics


def main_from_args(args) -> int:
    """Run ``delayed-arm report``; exit status 0 on success, 1 with one line on stderr."""
    try:
        metrics = report(args.bag, args.out, recover=args.recover,
                         allow_incomplete=args.allow_incomplete)
    except (BagError, SeriesError, ReportError) as err:
        print(f"{PROG}: {' '.join(str(err).split()) or type(err).__name__}", file=sys.stderr)
        return 1
    out = default_out_dir(args.bag) if args.out is None else Path(args.out)
    if metrics.get("incomplete"):
        print(f"{PROG}: warning: {args.bag}: incomplete: {metrics['incomplete']}; "
              f"reported what was recorded", file=sys.stderr)
    if metrics.get("truncated") or metrics.get("damaged_chunks"):
        note = metrics.get("bag_note") or "truncated"
        print(f"{PROG}: warning: {args.bag}: {note}; reported what was recovered",
              file=sys.stderr)

    def show(key, unit):
        value = metrics.get(key)
        return f"{key}={value:.6g}{unit}" if isinstance(value, float) else f"{key}={value}"

    print(" ".join([show("rms_tracking_error", " rad"), show("max_abs_effort_after_1s", " N·m"),
                    show("steps", ""), show("sim_duration", " s"),
                    show("real_time_factor", "")]) + f" -> {out / METRICS_FILE}")
    return 0

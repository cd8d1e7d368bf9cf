"""``results.csv``: one row per point, appended as points complete, sorted at the end.

Columns: ``point``, one per swept key (its value as JSON text, a string as
itself), ``status``, ``error``, then the metrics of ``METRIC_KEYS``
(empty when there is none, e.g. for a point that failed before running).
Rows are appended and flushed one by one, so a sweep that is killed loses
only the points in flight; a resumed sweep reads what is there (a last line
cut short by the kill is dropped) and runs only the points missing.  When
every point has its row the file is rewritten in spec order.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from delayed_arm_sim.core.param_yaml import ParameterError, read_text
from delayed_arm_sim.report.metrics import written_beside

RESULTS_FILE = "results.csv"
#: The metric columns, as metrics.json names them.
METRIC_KEYS = ("rms_tracking_error", "max_tracking_error", "max_abs_effort",
               "max_abs_effort_after_1s", "steps", "sim_duration", "wall_time")
STATUSES = ("ok", "diverged", "error")
#: A point the cluster lost (its worker died): not a result; --resume runs it again.
LOST = "lost"


class ResultsError(ValueError):
    """An existing results.csv that does not belong to this spec; one line."""


def columns(keys) -> list[str]:
    return ["point", *keys, "status", "error", *METRIC_KEYS]


def value_text(value) -> str:
    """A swept value as its CSV cell: JSON text (a list as ``[0.5, 0.2]``)."""
    return value if isinstance(value, str) else json.dumps(value)


def _metric_text(value) -> str:
    if value is None or isinstance(value, bool):
        return ""
    if isinstance(value, int):
        return str(value)
    value = float(value)
    return repr(value) if math.isfinite(value) else ""


def row_for(point, keys, result: dict) -> dict:
    """The CSV row (all text) of a point and its run's result."""
    row = {"point": str(point.index)}
    row.update({k: value_text(point.values[k]) for k in keys})
    row["status"] = result.get("status", "error")
    row["error"] = " ".join(str(result.get("error") or "").split())
    row.update({k: _metric_text(result.get(k)) for k in METRIC_KEYS})
    return row


def parse_row(row: dict) -> dict:
    """A CSV row read back: ``point`` an int, the metrics numbers (None if empty)."""
    out = dict(row)
    out["point"] = int(row["point"])
    for key in METRIC_KEYS:
        text = row.get(key) or ""
        out[key] = None if text == "" else (int(text) if key == "steps" else float(text))
    return out


def read_rows(path: Path, keys) -> dict[int, dict]:
    """The complete rows of an existing results.csv, by point index (text cells).

    A last line without its newline (the writer was killed mid-row) and rows
    that do not parse are left out: their points run again.  A file that is
    not a CSV table of UTF-8 text is one line (ResultsError).
    """
    try:
        text = read_text(path, "results table", max_bytes=1 << 30)
    except ParameterError as exc:
        raise ResultsError(str(exc)) from None
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text, newline=""))
    expected = columns(keys)
    if text and reader.fieldnames != expected:
        raise ResultsError(f"{path}: its columns are not this spec's "
                           f"({', '.join(reader.fieldnames or [])})")
    rows = {}
    try:
        for row in reader:
            try:
                index = parse_row(row)["point"]
            except (TypeError, ValueError):
                continue
            if row.get("status") in (*STATUSES, LOST) and None not in row.values():
                rows.setdefault(index, row)
    except csv.Error as exc:
        raise ResultsError(f"{path}: not a results table ({exc})") from None
    return rows


def append_row(file, keys, row: dict) -> None:
    """One row onto the open results.csv ``file`` (its header already written by
    ``write_sorted``), flushed: in the OS's hands, a killed process loses nothing."""
    csv.DictWriter(file, fieldnames=columns(keys), lineterminator="\n").writerow(row)
    file.flush()


def write_sorted(path: Path, keys, rows: dict[int, dict]) -> None:
    """Rewrite results.csv with these rows in point order (atomically)."""
    with written_beside(path) as part, open(part, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns(keys), lineterminator="\n")
        writer.writeheader()
        for index in sorted(rows):
            writer.writerow(rows[index])

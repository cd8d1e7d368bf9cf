"""The sweep's figures, from its results rows.

- 1-D grid: ``sweep_line.png``, the rms and max tracking error against the
  swept value (log scale), diverged points marked × at the top;
- 2-D grid: ``sweep_heatmap.png``, ``rms_tracking_error`` per cell (log
  colour scale), diverged cells hatched and labelled with the time they
  diverged at;
- random points only (a Monte Carlo): ``sweep_histogram.png`` of the rms
  tracking error, with the count of diverged points.

With random points crossed with a grid, a cell shows the median over its
points that held, and the number that diverged.  Other shapes get no figure.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from delayed_arm_sim.sweep.results import parse_row, value_text

METRIC = "rms_tracking_error"


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _cells(spec, points, rows):
    """{grid values as text: (finite metric values, diverged count, error count)}."""
    cells: dict = {}
    for point in points:
        row = rows.get(point.index)
        if row is None:
            continue
        row = parse_row(row)
        cell = tuple(value_text(point.values[k]) for k in spec.grid)
        values, diverged, errors = cells.setdefault(cell, ([], [0], [0]))
        if row["status"] == "diverged":
            diverged[0] += 1
        elif row["status"] == "error":
            errors[0] += 1
        elif row[METRIC] is not None and math.isfinite(row[METRIC]):
            values.append(row[METRIC])
    return {k: (v, d[0], e[0]) for k, (v, d, e) in cells.items()}


def _diverged_at(spec, points, rows, cell):
    """The simulated time the one point of a cell diverged at (None if not one point)."""
    found = [parse_row(rows[p.index])["sim_duration"] for p in points
             if p.index in rows and rows[p.index]["status"] == "diverged"
             and tuple(value_text(p.values[k]) for k in spec.grid) == cell]
    return found[0] if len(found) == 1 and not spec.uniform else None


def _median(values):
    return float(np.median(values)) if values else math.nan


def write_figures(spec, points, rows, out: Path) -> list[Path]:
    """Write the figure this sweep's shape calls for; the paths written."""
    out = Path(out)
    dims = len(spec.grid)
    if dims == 1:
        return [_line(spec, points, rows, out / "sweep_line.png")]
    if dims == 2:
        return [_heatmap(spec, points, rows, out / "sweep_heatmap.png")]
    if dims == 0 and spec.uniform:
        return [_histogram(spec, points, rows, out / "sweep_histogram.png")]
    return []


def _title(spec):
    extra = f", median of {spec.random_count} random points" if spec.uniform else ""
    return f"{spec.duration:g} s per point{extra}"


def _line(spec, points, rows, path):
    plt = _plt()
    key = next(iter(spec.grid))
    labels = [value_text(v) for v in spec.grid[key]]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec.grid[key])
    x = [float(v) for v in spec.grid[key]] if numeric else list(range(len(labels)))
    cells = _cells(spec, points, rows)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    rms = [_median(cells.get((t,), ([], 0, 0))[0]) for t in labels]
    ax.plot(x, rms, "o-", label="rms ‖q − y_r‖ (2nd half)")
    maxes = []
    for t in labels:
        idx = [p.index for p in points if value_text(p.values[key]) == t and p.index in rows]
        vals = [parse_row(rows[i])["max_tracking_error"] for i in idx
                if rows[i]["status"] == "ok"]
        maxes.append(_median([v for v in vals if v is not None]))
    ax.plot(x, maxes, "s--", label="max ‖q − y_r‖ (2nd half)")
    ax.set_yscale("log")
    top = np.nanmax([*rms, *maxes, 1e-6]) * 3
    bad = [(xi, cells.get((t,), ([], 0, 0))) for xi, t in zip(x, labels)]
    dx = [xi for xi, (_, d, _) in bad if d]
    if dx:
        ax.plot(dx, [top] * len(dx), "rx", markersize=10, label="diverged")
    ex = [xi for xi, (_, _, e) in bad if e]
    if ex:
        ax.plot(ex, [top] * len(ex), "k+", markersize=10, label="error")
    if not numeric:
        ax.set_xticks(x, labels)
    ax.set_xlabel(key)
    ax.set_ylabel("tracking error, rad")
    ax.set_title(_title(spec))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _heatmap(spec, points, rows, path):
    plt = _plt()
    from matplotlib.colors import LogNorm
    row_key, col_key = spec.grid
    row_labels = [value_text(v) for v in spec.grid[row_key]]
    col_labels = [value_text(v) for v in spec.grid[col_key]]
    cells = _cells(spec, points, rows)
    z = np.full((len(row_labels), len(col_labels)), np.nan)
    fig, ax = plt.subplots(figsize=(1.6 * len(col_labels) + 3, 0.9 * len(row_labels) + 2.5),
                           constrained_layout=True)
    for i, r in enumerate(row_labels):
        for j, c in enumerate(col_labels):
            z[i, j] = _median(cells.get((r, c), ([], 0, 0))[0])
    finite = z[np.isfinite(z) & (z > 0)]
    norm = LogNorm(finite.min(), finite.max()) if finite.size and finite.min() < finite.max() \
        else None
    image = ax.imshow(np.ma.masked_invalid(z), cmap="viridis", norm=norm, aspect="auto")
    fig.colorbar(image, ax=ax, label=f"{METRIC}, rad")
    for i, r in enumerate(row_labels):
        for j, c in enumerate(col_labels):
            values, diverged, errors = cells.get((r, c), ([], 0, 0))
            notes = []
            if values:
                notes.append(f"{z[i, j]:.3g}")
            if diverged:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="xx",
                                           edgecolor="red", linewidth=0))
                at = _diverged_at(spec, points, rows, (r, c))
                notes.append(f"diverged\nat {at:.3g} s" if at is not None and not values
                             else "diverged" if not values else f"{diverged} diverged")
            if errors:
                notes.append(f"{errors} error")
            box = None if values else {"facecolor": "white", "edgecolor": "red", "pad": 2}
            ax.text(j, i, "\n".join(notes) or "-", ha="center", va="center", fontsize=8,
                    color="white" if values else "red", bbox=box)
    ax.set_xticks(range(len(col_labels)), col_labels)
    ax.set_yticks(range(len(row_labels)), row_labels)
    ax.set_xlabel(col_key)
    ax.set_ylabel(row_key)
    ax.set_title(f"{METRIC} ({_title(spec)})")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _histogram(spec, points, rows, path):
    plt = _plt()
    values, diverged, errors = _cells(spec, points, rows).get((), ([], 0, 0))
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    if values:
        positive = [v for v in values if v > 0]
        bins = np.geomspace(min(positive), max(positive) * 1.0001, 30) \
            if len(positive) > 1 and min(positive) < max(positive) else 10
        ax.hist(values, bins=bins)
        if not isinstance(bins, int):
            ax.set_xscale("log")
    ax.set_xlabel(f"{METRIC}, rad")
    ax.set_ylabel("points")
    ax.set_title(f"{len(values)} held, {diverged} diverged, {errors} error "
                 f"({spec.duration:g} s per point; {', '.join(spec.uniform)})", fontsize=9)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

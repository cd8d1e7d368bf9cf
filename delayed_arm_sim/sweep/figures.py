"""The sweep's figures, from its results rows.

- 1-D grid: ``sweep_line.png``, the rms and max tracking error against the
  swept value (log scale), diverged points marked × at the top;
- 2-D grid: ``sweep_heatmap.png``, ``rms_tracking_error`` per cell (log
  colour scale), diverged cells hatched and labelled with the time they
  diverged at;
- 3-D and more: ``sweep_panels.png``, small multiples: the rms tracking error
  against the last key, a line per value of the one before, a panel per
  combination of the others; or, for law × period × feedback delay (the
  network-delay map), ``sweep_delay_map.png``, ``delay_map``'s figure;
- random points only (a Monte Carlo): ``sweep_histogram.png`` of the rms
  tracking error, with the count of diverged points.

The shape is that of the keys swept over more than one value.  With random
points crossed with a grid, a cell shows the median over its points that
held, and the number that diverged.  Other shapes get no figure.
"""

from __future__ import annotations

import itertools
import math
import textwrap
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from delayed_arm_sim.sweep.results import parse_row, value_text

METRIC = "rms_tracking_error"
DPI = 120


@dataclass
class _Cell:
    """The rows of one combination of grid values."""

    rms: list = field(default_factory=list)           # finite METRIC of the points that held
    worst: list = field(default_factory=list)         # their max_tracking_error
    diverged_at: list = field(default_factory=list)   # sim_duration of each diverged point
    errors: int = 0

    def median(self, values=None) -> float:
        values = self.rms if values is None else values
        return float(np.median(values)) if values else math.nan


def _cells(keys, points, rows) -> dict:
    """{values of ``keys`` as text: _Cell} over the points that have a row."""
    cells: dict = defaultdict(_Cell)
    for point in points:
        if point.index not in rows:
            continue
        row = parse_row(rows[point.index])
        cell = cells[tuple(value_text(point.values[k]) for k in keys)]
        if row["status"] == "diverged":
            cell.diverged_at.append(row["sim_duration"])
        elif row["status"] == "error":
            cell.errors += 1
        else:
            if row[METRIC] is not None and math.isfinite(row[METRIC]):
                cell.rms.append(row[METRIC])
            if row["max_tracking_error"] is not None:
                cell.worst.append(row["max_tracking_error"])
    return cells


def write_figures(spec, points, rows, out: Path) -> list[Path]:
    """Write the figure this sweep's shape calls for; the paths written."""
    from delayed_arm_sim.sweep import delay_map
    out = Path(out)
    keys = [k for k, values in spec.grid.items() if len(values) > 1]
    cells = _cells(keys, points, rows)
    axes = {delay_map.LAW, delay_map.PERIOD, delay_map.DELAY}
    if axes <= set(spec.grid) and set(keys) <= axes:
        path = out / "sweep_delay_map.png"
        delay_map.figure(delay_map.map_of(rows[i] for i in sorted(rows)), path)
        return [path]
    if len(keys) == 1:
        fig, path = _line(spec, keys[0], cells), out / "sweep_line.png"
    elif len(keys) == 2:
        fig, path = _heatmap(spec, keys, cells), out / "sweep_heatmap.png"
    elif len(keys) > 2:
        fig, path = _panels(spec, keys, cells), out / "sweep_panels.png"
    elif spec.uniform:
        fig, path = _histogram(spec, cells[()]), out / "sweep_histogram.png"
    else:
        return []
    fig.savefig(path, dpi=DPI)
    return [path]


def _title(spec):
    extra = f", median of {spec.random_count} random points" if spec.uniform else ""
    return f"{spec.duration:g} s per point{extra}"


def _line(spec, key, cells) -> Figure:
    labels = [value_text(v) for v in spec.grid[key]]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec.grid[key])
    x = [float(v) for v in spec.grid[key]] if numeric else list(range(len(labels)))
    column = [cells[(t,)] for t in labels]
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    rms = [cell.median() for cell in column]
    maxes = [cell.median(cell.worst) for cell in column]
    ax.plot(x, rms, "o-", label="rms ‖q − y_r‖ (2nd half)")
    ax.plot(x, maxes, "s--", label="max ‖q − y_r‖ (2nd half)")
    ax.set_yscale("log")
    top = np.nanmax([*rms, *maxes, 1e-6]) * 3
    for marks, style, label in (([xi for xi, c in zip(x, column) if c.diverged_at], "rx",
                                 "diverged"),
                                ([xi for xi, c in zip(x, column) if c.errors], "k+", "error")):
        if marks:
            ax.plot(marks, [top] * len(marks), style, markersize=10, label=label)
    if not numeric:
        ax.set_xticks(x, labels)
    ax.set_xlabel(key)
    ax.set_ylabel("tracking error, rad")
    ax.set_title(_title(spec))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def _heatmap(spec, keys, cells) -> Figure:
    row_key, col_key = keys
    row_labels = [value_text(v) for v in spec.grid[row_key]]
    col_labels = [value_text(v) for v in spec.grid[col_key]]
    z = np.array([[cells[(r, c)].median() for c in col_labels] for r in row_labels])
    fig = Figure(figsize=(1.6 * len(col_labels) + 3, 0.9 * len(row_labels) + 2.5),
                 layout="constrained")
    ax = fig.subplots()
    finite = z[np.isfinite(z) & (z > 0)]
    norm = LogNorm(finite.min(), finite.max()) if finite.size and finite.min() < finite.max() \
        else None
    image = ax.imshow(np.ma.masked_invalid(z), cmap="viridis", norm=norm, aspect="auto")
    fig.colorbar(image, ax=ax, label=f"{METRIC}, rad")
    for i, r in enumerate(row_labels):
        for j, c in enumerate(col_labels):
            cell = cells[(r, c)]
            notes = [f"{z[i, j]:.3g}"] if cell.rms else []
            if cell.diverged_at:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="xx",
                                       edgecolor="red", linewidth=0))
                if cell.rms:
                    notes.append(f"{len(cell.diverged_at)} diverged")
                elif len(cell.diverged_at) == 1 and not spec.uniform:
                    notes.append(f"diverged\nat {cell.diverged_at[0]:.3g} s")
                else:
                    notes.append("diverged")
            if cell.errors:
                notes.append(f"{cell.errors} error")
            box = None if cell.rms else {"facecolor": "white", "edgecolor": "red", "pad": 2}
            ax.text(j, i, "\n".join(notes) or "-", ha="center", va="center", fontsize=8,
                    color="white" if cell.rms else "red", bbox=box)
    ax.set_xticks(range(len(col_labels)), col_labels)
    ax.set_yticks(range(len(row_labels)), row_labels)
    ax.set_xlabel(col_key)
    ax.set_ylabel(row_key)
    ax.set_title(f"{METRIC} ({_title(spec)})")
    return fig


def _histogram(spec, cell) -> Figure:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    values = cell.rms
    if values:
        positive = [v for v in values if v > 0]
        bins = np.geomspace(min(positive), max(positive) * 1.0001, 30) \
            if len(positive) > 1 and min(positive) < max(positive) else 10
        ax.hist(values, bins=bins)
        if not isinstance(bins, int):
            ax.set_xscale("log")
    ax.set_xlabel(f"{METRIC}, rad")
    ax.set_ylabel("points")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(textwrap.fill(f"{len(values)} held, {len(cell.diverged_at)} diverged, "
                               f"{cell.errors} error ({spec.duration:g} s per point; "
                               f"{', '.join(spec.uniform)})", 80), fontsize=9)
    return fig


def _panels(spec, keys, cells) -> Figure:
    *outer, hue, x_key = keys
    labels = {k: [value_text(v) for v in spec.grid[k]] for k in keys}
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool)
                  for v in spec.grid[x_key])
    x = [float(v) for v in spec.grid[x_key]] if numeric else list(range(len(labels[x_key])))
    combos = list(itertools.product(*(labels[k] for k in outer)))
    ncols = min(len(combos), 4)
    nrows = math.ceil(len(combos) / ncols)
    fig = Figure(figsize=(3.2 * ncols + 1, 2.6 * nrows + 1), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    for ax, combo in zip(axes, combos):
        for value in labels[hue]:
            column = [cells[(*combo, value, t)] for t in labels[x_key]]
            line, = ax.plot(x, [c.median() for c in column], "o-", ms=3,
                            label=f"{hue} = {value}")
            lost = [xi for xi, c in zip(x, column) if c.diverged_at or c.errors]
            ax.plot(lost, [0.95] * len(lost), "x", color=line.get_color(),
                    transform=ax.get_xaxis_transform())
        ax.set_yscale("log")
        ax.set_title(", ".join(f"{k} = {v}" for k, v in zip(outer, combo)), fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        if not numeric:
            ax.set_xticks(x, labels[x_key])
    for ax in axes[len(combos):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.supxlabel(x_key)
    fig.supylabel(f"{METRIC}, rad")
    fig.suptitle(f"{METRIC} ({_title(spec)}; × at the top: diverged or failed)")
    return fig

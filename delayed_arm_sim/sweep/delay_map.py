"""The delay margins of the relays, from a ``network_delay`` sweep's ``results.csv``.

For each law and control period: the largest constant feedback delay whose
run stayed bounded, and the rms tracking error against the delay.  Bounded
means: the divergence guard did not trip (status ``ok``) and the rms error
over the second half stayed below ``BOUNDED_RMS``.

    python -m delayed_arm_sim.sweep.delay_map runs/sweeps/network_delay/results.csv \
        [--out docs/results]

writes ``network_delay.png`` and ``network_delay.md`` (the table) into ``--out``
and prints the table.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

from delayed_arm_sim.sweep.results import parse_row

LAW, PERIOD, DELAY = "controller.law", "/**.control_period", "feedback_delay.delay"
LAWS = ("adaptive_nn", "pd_gravity", "computed_torque")


def laws_of(cells: dict) -> list:
    """The laws of a map: the shipped ones in LAWS' order, then any plug-in."""
    swept = {law for law, _ in cells}
    return [law for law in LAWS if law in swept] + sorted(swept - set(LAWS))
#: rms error (rad) above which a run that did not trip the guard still counts as lost.
BOUNDED_RMS = 0.05


def read_map(path: Path) -> dict:
    """{(law, period): [(delay, status, rms), ...] sorted by delay}."""
    cells = defaultdict(list)
    with open(path, newline="") as stream:
        for row in map(parse_row, csv.DictReader(stream)):
            cells[(row[LAW], json.loads(row[PERIOD]))].append(
                (json.loads(row[DELAY]), row["status"], row["rms_tracking_error"]))
    return {key: sorted(rows) for key, rows in cells.items()}


def bounded(status, rms) -> bool:
    return status == "ok" and rms is not None and rms < BOUNDED_RMS


def margin(rows):
    """The largest delay below which every delay of the grid stayed bounded
    (None: not even the undelayed run)."""
    best = None
    for delay, status, rms in rows:
        if not bounded(status, rms):
            break
        best = delay
    return best


def table(cells: dict) -> str:
    periods = sorted({period for _, period in cells})
    head = ("| largest bounded delay; rms at 0 → at it | "
            + " | ".join(f"T_s = {p * 1e3:g} ms" for p in periods) + " |")
    lines = [head, "|---|" + "---|" * len(periods)]
    for law in laws_of(cells):
        out = []
        for period in periods:
            rows = cells.get((law, period))
            if not rows:
                out.append("–")
                continue
            m = margin(rows)
            if m is None:
                out.append("diverges undelayed")
                continue
            undelayed = rows[0][2]
            at = next(r for r in rows if r[0] == m)
            beyond = next((r[0] for r in rows if r[0] > m), None)
            text = f"{m * 1e3:g} ms = {round(m / period)} T_s"
            if beyond is not None:
                text += f" ({beyond * 1e3:g} ms lost)"
            out.append(f"{text}; rms {undelayed:.2e} → {at[2]:.2e}")
        lines.append(f"| {law} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def figure(cells: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    periods = sorted({period for _, period in cells})
    laws = laws_of(cells)
    fig = Figure(figsize=(4.2 * len(laws), 3.8), layout="tight")
    axes = fig.subplots(1, len(laws), sharey=True, squeeze=False)[0]
    for ax, law in zip(axes, laws):
        for i, period in enumerate(periods):
            rows = cells.get((law, period), [])
            ok = [(d * 1e3, rms) for d, status, rms in rows if bounded(status, rms)]
            lost = [d * 1e3 for d, status, rms in rows if not bounded(status, rms)]
            line, = ax.plot([d for d, _ in ok], [r for _, r in ok], "o-", ms=3,
                            label=f"T_s = {period * 1e3:g} ms")
            if lost:
                # one row of crosses per period, above the bounded runs
                ax.plot(lost, [0.02 * 1.5 ** i] * len(lost), "x", color=line.get_color(), ms=5)
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_yscale("log")
        ax.set_xlabel("feedback delay d (ms)")
        ax.set_title(law)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("rms ‖q − y_r‖ over 2.5–5 s (rad)\n× (one row per T_s): not bounded")
    axes[-1].legend(fontsize=8)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="delay_map", description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    args = parser.parse_args(argv)
    try:
        cells = read_map(args.results)
    except (OSError, KeyError, ValueError) as exc:
        print(f"delay_map: {args.results}: cannot read the sweep's results ({exc})",
              file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    figure(cells, args.out / "network_delay.png")
    text = table(cells)
    (args.out / "network_delay.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

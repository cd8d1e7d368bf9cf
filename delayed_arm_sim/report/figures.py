"""The paper's figures (and one more) as PNG, from a ``Recording``.

- ``fig1_tracking.png``: Figure 1, x1 = [q1, q2] against y_r (two panels);
- ``fig2_states.png``: Figure 2, x11 = q1, x12 = q2, x21 = q̇1, x22 = q̇2;
- ``fig3_control.png``: Figure 3, u1 and u2.  The first instants' torque
  reaches thousands of N·m, so each joint has two panels: the whole run with
  the torque axis fitted to t ≥ 1 s (the spike is clipped and its peak
  written on the panel), and the first 0.1 s at full scale;
- ``fig4_tracking_error.png``: ‖q − y_r‖ on a log scale, the second-half
  window (the one metrics.json measures) shaded;
- ``fig5_diagnostics.png``: the law's diagnostics (/controller/diagnostics), a
  panel per signal (both joints in one), for any law that publishes some.

Matplotlib's object API: no display, no pyplot state.
Lines of more than ``MAX_POINTS`` samples are drawn through a min/max
envelope per bucket, so a spike one sample wide is still drawn.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from delayed_arm_sim.core.timebase import seconds_to_ns
from delayed_arm_sim.report.metrics import second_half, tracking_error, written_beside

#: Points drawn per line at most (besides the first and last sample).
MAX_POINTS = 5000
#: How much of the start Figure 3 shows at full scale, s.
SPIKE_WINDOW = 0.1
#: Figure 3's main panels fit the torque axis to t >= this, s.
SETTLED_AFTER = 1.0

DPI = 110
FILES = {
    "fig1": "fig1_tracking.png",
    "fig2": "fig2_states.png",
    "fig3": "fig3_control.png",
    "fig4": "fig4_tracking_error.png",
    "fig5": "fig5_diagnostics.png",
}


def envelope(t, y, max_points: int = MAX_POINTS):
    """(t, y) thinned to about max_points samples, keeping each bucket's min and max.

    Samples stay in time order; the first and last are always kept; NaN
    (a gap) stays a gap.
    """
    t = np.asarray(t)
    y = np.asarray(y, dtype=float)
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    size = math.ceil(n / buckets)
    pad = buckets * size - n
    nan = np.isnan(y)
    low = np.concatenate([np.where(nan, np.inf, y), np.full(pad, np.inf)])
    high = np.concatenate([np.where(nan, -np.inf, y), np.full(pad, -np.inf)])
    base = np.arange(buckets) * size
    i_min = low.reshape(buckets, size).argmin(axis=1) + base
    i_max = high.reshape(buckets, size).argmax(axis=1) + base
    idx = np.unique(np.concatenate([[0, n - 1], i_min, i_max]))
    idx = idx[idx < n]
    return t[idx], y[idx]


def _figure(width=10.0, height=6.5) -> Figure:
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _plot(ax, t, y, *args, **kwargs):
    tt, yy = envelope(t, y)
    return ax.plot(tt, yy, *args, **kwargs)


def _reference_in_range(rec):
    """The recorded reference over the joint-state time range."""
    if len(rec.t_ns) == 0:
        return rec.t_ref, rec.ref_pos
    keep = (rec.t_ref_ns >= rec.t_ns[0]) & (rec.t_ref_ns <= rec.t_ns[-1])
    return rec.t_ref[keep], rec.ref_pos[keep]


def _legend(ax):
    """Above the panel, right-aligned: never over the curves."""
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=4, frameon=False,
              borderaxespad=0.2, fontsize=9)


def _time_axis(ax, rec):
    ax.set_xlabel("t (s)")
    if len(rec.t):
        ax.set_xlim(rec.t[0], rec.t[-1] if rec.t[-1] > rec.t[0] else rec.t[0] + 1e-3)
    ax.grid(True, alpha=0.3)


def fig1_tracking(rec) -> Figure:
    """Figure 1: x1 = [q1, q2] and the reference y_r."""
    fig = _figure()
    axes = fig.subplots(2, 1, sharex=True)
    t_ref, y_ref = _reference_in_range(rec)
    for j, ax in enumerate(axes):
        i = j + 1
        _plot(ax, rec.t, rec.q[:, j], color="C0", lw=1.4, label=rf"$x_{{1{i}}} = q_{i}$")
        _plot(ax, t_ref, y_ref[:, j], color="C3", lw=1.2, ls="--", label=rf"$y_{{r{i}}}$")
        ax.set_ylabel(rf"joint {i} angle $q_{i}$ (rad)")
        _legend(ax)
        _time_axis(ax, rec)
    axes[0].set_xlabel("")
    fig.suptitle(r"Figure 1: trajectories of $x_1$ and reference $y_r$")
    return fig


def fig2_states(rec) -> Figure:
    """Figure 2: x11, x12 (joint angles) and x21, x22 (joint velocities)."""
    fig = _figure(11.0, 7.0)
    axes = fig.subplots(2, 2, sharex=True)
    panels = [
        (axes[0, 0], rec.q[:, 0], r"$x_{11} = q_1$", "rad"),
        (axes[0, 1], rec.q[:, 1], r"$x_{12} = q_2$", "rad"),
        (axes[1, 0], rec.qdot[:, 0], r"$x_{21} = \dot q_1$", "rad/s"),
        (axes[1, 1], rec.qdot[:, 1], r"$x_{22} = \dot q_2$", "rad/s"),
    ]
    for k, (ax, y, name, unit) in enumerate(panels):
        _plot(ax, rec.t, y, color=f"C{k}", lw=1.2, label=name)
        ax.set_ylabel(f"{name} ({unit})")
        _legend(ax)
        _time_axis(ax, rec)
    for ax in axes[0]:
        ax.set_xlabel("")
    fig.suptitle(r"Figure 2: trajectories of $x_{11}$, $x_{12}$, $x_{21}$ and $x_{22}$")
    return fig


def _limits(y, margin=0.08):
    y = y[np.isfinite(y)]
    if len(y) == 0:
        return None
    low, high = float(y.min()), float(y.max())
    span = high - low or max(abs(high), 1.0)
    return low - margin * span, high + margin * span


def fig3_control(rec) -> Figure:
    """Figure 3: u1, u2; whole run fitted to t >= 1 s, and the first 0.1 s in full."""
    fig = _figure(12.0, 7.0)
    axes = fig.subplots(2, 2, width_ratios=[3, 1])
    t = rec.t_u
    t0 = t[0] if len(t) else 0.0
    settled = rec.t_u_ns >= seconds_to_ns(SETTLED_AFTER)
    start = t <= t0 + SPIKE_WINDOW
    for j in range(2):
        i = j + 1
        main, zoom = axes[j]
        u = rec.u[:, j]
        # u_k is held over [t_k, t_k + T_s): drawn as steps
        _plot(main, t, u, color=f"C{j}", lw=1.0, drawstyle="steps-post", label=rf"$u_{i}$")
        main.set_ylabel(rf"$u_{i}$ (N$\cdot$m)")
        _time_axis(main, rec)
        if len(t):
            main.set_xlim(t0, t[-1] if t[-1] > t0 else t0 + 1e-3)
        limits = _limits(u[settled]) if settled.any() else None
        if limits is not None:
            main.set_ylim(*limits)
            finite = np.abs(u[np.isfinite(u)])
            peak = float(finite.max()) if len(finite) else 0.0
            if peak > max(abs(limits[0]), abs(limits[1])):
                main.set_title(f"axis fitted to t ≥ {SETTLED_AFTER:g} s; initial peak "
                               f"|u{i}| = {peak:.0f} N·m clipped (see right)",
                               loc="left", fontsize=8)
        _legend(main)
        few = int(start.sum()) < 100
        _plot(zoom, t[start], u[start], color=f"C{j}", lw=1.0, drawstyle="steps-post",
              marker="." if few else None)
        zoom.set_xlabel("t (s)")
        zoom.set_title(f"t = {t0:.2f}–{t0 + SPIKE_WINDOW:.2f} s, full scale", fontsize=9,
                       loc="left")
        zoom.grid(True, alpha=0.3)
        if start.any():
            zoom.set_xlim(t0, t0 + SPIKE_WINDOW)
    axes[0, 0].set_xlabel("")
    axes[0, 1].set_xlabel("")
    fig.suptitle(r"Figure 3: trajectories of the control input $u$")
    return fig


def fig4_tracking_error(rec) -> Figure:
    """‖q − y_r‖ on a log scale (not a figure of the paper)."""
    fig = _figure(10.0, 4.5)
    ax = fig.subplots()
    raw = tracking_error(rec)
    e = np.where(raw > 0, raw, np.nan)       # log scale: zero has no place
    _plot(ax, rec.t, e, color="C0", lw=1.0, label=r"$\|q - y_r\|$")
    window = second_half(rec)
    if window.any():
        ax.axvspan(rec.t[window][0], rec.t[-1], color="C2", alpha=0.12,
                   label="second half (metrics.json)")
        used = raw[window & np.isfinite(raw)]   # as metrics.json computes it
        if len(used):
            rms = float(np.sqrt(np.mean(used ** 2)))
            ax.axhline(rms, color="C3", ls="--", lw=1.0, label=f"RMS = {rms:.3g} rad")
    if np.isfinite(e).any():
        ax.set_yscale("log")
    ax.set_ylabel(r"$\|q - y_r\|$ (rad)")
    _time_axis(ax, rec)
    ax.legend(loc="upper right", fontsize=9)
    ax.set_title("Tracking error (supplementary, not a figure of the paper)", loc="left")
    return fig


def fig5_diagnostics(rec) -> Figure:
    """The law's diagnostics, one panel per signal ("z1.joint1" and "z1.joint2" in one)."""
    signals: dict[str, list[str]] = {}
    for label in rec.diagnostics:
        signals.setdefault(label.rsplit(".joint", 1)[0], []).append(label)
    rows = math.ceil(len(signals) / 2)
    fig = _figure(10.0, 1.0 + 1.6 * rows)
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False).ravel()
    for ax, (signal, labels) in zip(axes, signals.items()):
        for i, label in enumerate(labels):
            _plot(ax, rec.t_diag, rec.diagnostics[label], color=f"C{i}", lw=0.9,
                  label=label[len(signal) + 1:] or None)
        ax.set_title(signal, loc="left", fontsize=9)
        ax.grid(True, alpha=0.3)
        if len(labels) > 1:
            ax.legend(loc="upper right", fontsize=8)
    for ax in axes[len(signals):]:
        ax.set_visible(False)
    for ax in axes[-2:]:
        ax.set_xlabel("t (s)")
    return fig


def write_figures(rec, out_dir, gap: str | None = None) -> dict:
    """The figures into out_dir, fig5 where the law published diagnostics;
    {'fig1': path, ...}.  ``gap``: an incomplete recording's first gap, which
    every title names with the span the figure shows."""
    makers = {"fig1": fig1_tracking, "fig2": fig2_states, "fig3": fig3_control,
              "fig4": fig4_tracking_error}
    if rec.diagnostics:
        makers["fig5"] = fig5_diagnostics
    paths = {key: Path(out_dir) / FILES[key] for key in makers}
    for key, make in makers.items():
        fig = make(rec)
        if gap:
            span = f"t = {rec.t[0]:.4f}–{rec.t[-1]:.4f} s" if len(rec.t) else "no samples"
            title = (fig.get_suptitle() if hasattr(fig, "get_suptitle")  # matplotlib >= 3.8
                     else fig._suptitle.get_text() if fig._suptitle else "")  # Ubuntu 24.04: 3.6
            fig.suptitle(f"{title}{chr(10) if title else ''}incomplete recording: {span} "
                         f"shown; {gap}", fontsize=10)
        with written_beside(paths[key]) as part:
            fig.savefig(part, dpi=DPI, format="png")
    return paths

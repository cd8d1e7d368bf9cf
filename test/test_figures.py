"""Figures: written as valid PNG of a sensible size; the envelope keeps spikes."""

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import report_helpers as rh  # noqa: E402

from delayed_arm_sim.report.figures import FILES, envelope, write_figures  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(path):
    """(width, height) from the IHDR chunk, after checking its CRC."""
    data = Path(path).read_bytes()
    assert data[:8] == PNG_MAGIC
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    body = data[16:29]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(kind + body) == crc
    assert data.endswith(b"IEND\xaeB`\x82")
    return struct.unpack(">II", body[:8])


def long_recording(n=30000, period_ns=200_000):
    """A 6 s run at 5 kHz: q = y_r + a decaying error, u with a start spike."""
    t_ns = np.arange(n, dtype=np.int64) * period_ns
    t = t_ns / 1e9
    y_r = np.stack([1.5 * np.sin(t), 1.5 * np.cos(t)], axis=1)
    q = y_r - np.stack([0 * t, 1.5 * np.exp(-19 * t)], axis=1) + 1e-3 * np.sin(5 * t)[:, None]
    u = np.stack([3 * np.sin(t) - 900 * np.exp(-t / 0.004), 2 * np.cos(t)], axis=1)
    return rh.recording(t_ns=t_ns, t=t, q=q, qdot=np.gradient(q, t, axis=0), effort_held=u,
                        t_u_ns=t_ns, t_u=t, u=u, t_ref_ns=t_ns, t_ref=t, ref_pos=y_r,
                        ref_vel=y_r, ref_acc=y_r, y_r=y_r, y_r_dot=y_r, y_r_ddot=y_r,
                        t_diag_ns=t_ns[:0], t_diag=t[:0], diagnostics={})


@pytest.mark.parametrize("make", [rh.recording, long_recording], ids=["table", "long"])
def test_all_figures_written_as_png(tmp_path, make):
    paths = write_figures(make(), tmp_path)
    assert set(paths) == {"fig1", "fig2", "fig3", "fig4"} | ({"fig5"} if make().diagnostics else set())
    for key, path in paths.items():
        assert path == tmp_path / FILES[key]
        width, height = png_size(path)
        assert 700 <= width <= 2000 and 400 <= height <= 1200, (key, width, height)
        assert path.stat().st_size > 10_000          # drawn, not blank


def test_file_names_are_the_documented_ones():
    assert FILES == {"fig1": "fig1_tracking.png", "fig2": "fig2_states.png",
                     "fig3": "fig3_control.png", "fig4": "fig4_tracking_error.png",
                     "fig5": "fig5_diagnostics.png"}


def test_envelope_keeps_a_one_sample_spike():
    n = 100_000
    t = np.arange(n) * 1e-4
    y = np.sin(t)
    y[54_321] = 500.0
    y[77_777] = -300.0
    tt, yy = envelope(t, y, max_points=5000)
    assert len(tt) <= 5002
    assert yy.max() == 500.0 and yy.min() == -300.0
    assert tt[0] == t[0] and tt[-1] == t[-1]
    assert np.all(np.diff(tt) > 0)
    # every kept point is a real sample
    idx = np.rint(tt / 1e-4).astype(int)
    assert np.array_equal(yy, y[idx])


def test_envelope_leaves_short_lines_and_gaps():
    t = np.arange(10.0)
    y = t ** 2
    tt, yy = envelope(t, y, max_points=5000)
    assert tt is t and yy.tolist() == y.tolist()
    t = np.arange(20_000.0)
    y = np.ones(20_000)
    y[5_000:10_000] = np.nan
    tt, yy = envelope(t, y, max_points=1000)
    gap = (tt >= 5_000) & (tt < 10_000)
    assert gap.any() and np.isnan(yy[gap]).all()
    assert (yy[~gap] == 1.0).all()


@pytest.mark.processes
def test_no_display_and_no_pyplot(tmp_path):
    code = ("import sys; sys.path.insert(0, 'test'); import report_helpers as rh; "
            "from delayed_arm_sim.report.figures import write_figures; "
            f"write_figures(rh.recording(), {str(tmp_path)!r}); "
            "assert 'matplotlib.pyplot' not in sys.modules")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    root = Path(__file__).resolve().parent.parent
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", code], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert png_size(tmp_path / "fig3_control.png")[0] > 0


def test_diverged_and_one_sample_runs_still_draw(tmp_path):
    rec = rh.recording()
    rec.q[4:] = np.inf
    rec.qdot[4:] = np.nan
    rec.u[4:] = np.nan
    (tmp_path / "diverged").mkdir()
    for key, path in write_figures(rec, tmp_path / "diverged").items():
        assert png_size(path)[0] > 0, key
    one = slice(0, 1)
    base = rh.recording()
    single = rh.recording(t_ns=base.t_ns[one], t=base.t[one], q=base.q[one],
                          qdot=base.qdot[one], effort_held=base.effort_held[one],
                          t_u_ns=base.t_u_ns[one], t_u=base.t_u[one], u=base.u[one],
                          y_r=base.y_r[one])
    (tmp_path / "single").mkdir()
    for key, path in write_figures(single, tmp_path / "single").items():
        assert png_size(path)[0] > 0, key

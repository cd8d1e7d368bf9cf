"""The closed loop of docs/MODEL.md "Sampling", written once and compiled.

At t_k = k T_s: the plant's sample q(t_k), q̇(t_k); the reference y_r(t_k),
ẏ_r(t_k), ÿ_r(t_k); the law's u_k from them; then the plant integrates over
[t_k, t_k + T_s) with u_k held.  This is the order lockstep imposes on the
nodes, which call the same compiled single steps (``plant_step``,
``reference_at_step``, the law's ``step``) one message at a time; ``simulate``
runs N of them in compiled code and hands back the series as arrays.  The
law's step is an argument of the kernel (``law_interface.STEP_TYPE``): one
machine code, compiled and cached once, runs every law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import typeof

from delayed_arm_sim.core.arm_model import PERIOD, plant_params
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.law_interface import (
    STEP_TYPE,
    carries_diagnostics,
    diagnostics_count,
    load_law,
)
from delayed_arm_sim.core.signals import sinusoid_array_of
from delayed_arm_sim.core.simulator import (
    DOMAIN_ERROR,
    EFFORT,
    K,
    NONFINITE_COMMAND,
    OK,
    divergence_message,
    plant_state,
    plant_step,
)
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.core.transport_delay import relay_arrays, relay_step
from reference_gen.reference import reference_at_step

#: Steps per call of the compiled kernel: between two calls ``simulate`` reports
#: progress and may stop (a Ctrl-C), never per step.
CHUNK_STEPS = 50_000


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """The series of a closed-loop run, one row per sample t_k (k = 0 .. steps − 1).
    (Compared and hashed by identity: its fields are arrays.)"""

    t_ns: np.ndarray              # int64 [N], k · T_s
    q: np.ndarray                 # float64 [N, 2], q(t_k)
    qdot: np.ndarray              # float64 [N, 2], q̇(t_k)
    effort_held: np.ndarray       # float64 [N, 2], torque held when sample k was taken
    u: np.ndarray                 # float64 [N, 2], u_k computed at t_k
    y_r: np.ndarray               # float64 [N, 2]
    y_r_dot: np.ndarray           # float64 [N, 2]
    y_r_ddot: np.ndarray          # float64 [N, 2]
    diagnostics_t_ns: np.ndarray  # int64 [M], every diagnostics_every-th sample
    diagnostics: np.ndarray       # float64 [M, D], labels ``diagnostic_labels``
    steps: int                    # N: samples whose command was computed
    error: str | None             # the divergence guard's one line, or None
    diverged_at: float | None     # simulated s the guard names, or None
    control_period_ns: int
    interrupted: bool = False     # stopped early by ``stop`` (not an error)
    # None without the relay: what the controller used at t_k
    # (q1, q2, q̇1, q̇2, effort1, effort2 of /feedback_delay/joint_states), and the
    # command the plant stepped on (/command_delay/effort_command)
    feedback: np.ndarray | None = None        # float64 [N, 6]
    command: np.ndarray | None = None         # float64 [N, 2]
    diagnostic_labels: tuple = ()             # the law's DIAGNOSTIC_LABELS


@njit
def _kernel(X, P, S, C, R, period_ns, diag_every, first, last, out, q, qdot, effort, u,
            y_r, y_r_dot, y_r_ddot, diagnostics, progress, step, FB, fb_on, fb_out,
            CB, cmd_on, cmd_out):
    """Steps first .. last − 1 into the arrays; (steps done in all, plant status).

    ``step``: the law's (S its state, C its parameters).  FB, CB: the feedback
    and command relays (``transport_delay.relay_arrays``), used where
    ``fb_on`` / ``cmd_on``: the law sees the feedback relay's output at t_k,
    the plant steps on the command relay's."""
    fb_in = np.empty(6)
    cmd_in = np.empty(2)
    for k in range(first, last):
        progress[0] = k
        t_ns = k * period_ns
        x1, x2, v1, v2 = X[0], X[1], X[2], X[3]
        q[k, 0], q[k, 1], qdot[k, 0], qdot[k, 1] = x1, x2, v1, v2
        effort[k, 0], effort[k, 1] = X[EFFORT], X[EFFORT + 1]
        if fb_on:
            fb_in[0], fb_in[1], fb_in[2], fb_in[3] = x1, x2, v1, v2
            fb_in[4], fb_in[5] = X[EFFORT], X[EFFORT + 1]
            held = FB[6]
            relay_step(FB[0], FB[1], FB[2], FB[3], FB[4], FB[5], t_ns, fb_in, held)
            fb_out[k, :] = held
            x1, x2, v1, v2 = held[0], held[1], held[2], held[3]
        y1, y2, yd1, yd2, ydd1, ydd2 = reference_at_step(R, period_ns, k)
        y_r[k, 0], y_r[k, 1] = y1, y2
        y_r_dot[k, 0], y_r_dot[k, 1] = yd1, yd2
        y_r_ddot[k, 0], y_r_ddot[k, 1] = ydd1, ydd2
        step(S, C, t_ns / 1e9, x1, x2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out)
        u1, u2 = out[0], out[1]
        u[k, 0], u[k, 1] = u1, u2
        if carries_diagnostics(k, diag_every):
            row = k // diag_every
            for i in range(diagnostics.shape[1]):
                diagnostics[row, i] = out[2 + i]
        if cmd_on:
            cmd_in[0], cmd_in[1] = u1, u2
            held = CB[6]
            relay_step(CB[0], CB[1], CB[2], CB[3], CB[4], CB[5], t_ns, cmd_in, held)
            cmd_out[k, 0], cmd_out[k, 1] = held[0], held[1]
            u1, u2 = held[0], held[1]
        status = plant_step(X, P, u1, u2)
        if status != OK:
            return k + 1, status
    return last, OK


def _compiled(args):
    """The kernel for these arguments' types, the law's step typed
    ``STEP_TYPE``: compiled (or loaded from the cache) once for every law."""
    if not hasattr(_kernel, "overloads"):  # NUMBA_DISABLE_JIT=1: plain Python
        return _kernel
    types = tuple(STEP_TYPE if i == _STEP_ARG else typeof(a) for i, a in enumerate(args))
    if types not in _kernel.overloads:
        _kernel.compile(types)
    return _kernel.overloads[types].entry_point


_STEP_ARG = 19


def simulate(plant_cfg, ref_cfg, ctl_cfg, steps: int | None = None, *,
             progress=None, stop=None, relays=None) -> SimulationResult:
    """``steps`` samples (default: the plant's ``duration``) of the closed loop.

    ``relays``: ``params.transport_delay_configs`` of the tree,
    {"feedback_delay": ..., "command_delay": ...}, each optional.

    ``progress(sim_seconds)`` and ``stop()`` (true: end early) are called
    between chunks of ``CHUNK_STEPS`` compiled steps.  On divergence the
    arrays end with the sample whose command made the plant diverge.
    """
    if steps is None:
        steps = plant_cfg.steps
    if steps is None or steps < 0:
        raise ValueError("simulate: steps (or the plant's duration) must be given")
    period_ns = plant_cfg.control_period_ns
    diag_every = ctl_cfg.diagnostics_every
    X, P = plant_state(plant_cfg), plant_params(plant_cfg)
    law = load_law(ctl_cfg.law)
    S, C = law.arrays(ctl_cfg)
    R = sinusoid_array_of(ref_cfg.signal)
    out = np.zeros(2 + len(law.labels))
    pairs = [np.zeros((steps, 2)) for _ in range(7)]
    q, qdot, effort, u, y_r, y_r_dot, y_r_ddot = pairs
    diagnostics = np.zeros((diagnostics_count(steps, diag_every), len(law.labels)))
    mark = np.zeros(1, dtype=np.int64)
    relays = relays or {}
    fb_cfg, cmd_cfg = relays.get("feedback_delay"), relays.get("command_delay")
    FB, CB = relay_arrays(fb_cfg, period_ns, 6), relay_arrays(cmd_cfg, period_ns, 2)
    fb_out = np.zeros((steps if fb_cfg else 0, 6))
    cmd_out = np.zeros((steps if cmd_cfg else 0, 2))
    done, status, overflow_text, interrupted = 0, OK, None, False
    while done < steps and status == OK:
        last = min(steps, done + CHUNK_STEPS)
        try:
            args = (X, P, S, C, R, period_ns, diag_every, done, last, out, q, qdot, effort, u,
                    y_r, y_r_dot, y_r_ddot, diagnostics, mark, law.step, FB,
                    fb_cfg is not None, fb_out, CB, cmd_cfg is not None, cmd_out)
            done, status = _compiled(args)(*args)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            # plain Python (NUMBA_DISABLE_JIT=1) raises where compiled code gives inf/NaN
            done, status, overflow_text = int(mark[0]) + 1, DOMAIN_ERROR, str(exc)
        if progress is not None:
            progress(ns_to_seconds(done * period_ns))
        if status == OK and done < steps and stop is not None and stop():
            interrupted = True
            break
    error = diverged_at = None
    if status != OK:
        error = divergence_message(status, X, P, out[0], out[1], overflow_text)
        if status == NONFINITE_COMMAND:
            error += f" of the law {law.name}"
        diverged_at = int(X[K]) * float(P[PERIOD])
    n = done
    t_ns = np.arange(n, dtype=np.int64) * period_ns
    return SimulationResult(
        t_ns=t_ns, q=q[:n], qdot=qdot[:n], effort_held=effort[:n], u=u[:n], y_r=y_r[:n],
        y_r_dot=y_r_dot[:n], y_r_ddot=y_r_ddot[:n],
        diagnostics_t_ns=t_ns[::diag_every].copy(), diagnostics=diagnostics[:diagnostics_count(n, diag_every)],
        steps=n, error=error, diverged_at=diverged_at, control_period_ns=period_ns,
        interrupted=interrupted, feedback=fb_out[:n] if fb_cfg else None,
        command=cmd_out[:n] if cmd_cfg else None, diagnostic_labels=law.labels)


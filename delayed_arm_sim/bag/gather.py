"""The compiled copy of a column of messages into MCAP Message records.

``BagWriter.write_columns`` lays every message of a headless bag out in write
order in one buffer; ``gather`` copies one column's rows there, each with its
record head, in one pass (no per-message Python, no intermediate copies).
"""

from __future__ import annotations

from delayed_arm_sim.core.jit import njit


@njit
def _u64(out, at, value):
    for b in range(8):
        out[at + b] = (value >> (8 * b)) & 0xFF


@njit
def gather(out, at, payloads, channel, log_times):
    """Row i of ``payloads`` (N, L) uint8 as the Message record at byte ``at[i]``
    of ``out``: opcode 0x05, record length 22 + L, ``channel`` (u16), sequence
    0, log time and publish time ``log_times[i]``, then the row."""
    length = payloads.shape[1]
    for i in range(payloads.shape[0]):
        p = at[i]
        out[p] = 0x05
        _u64(out, p + 1, 22 + length)
        out[p + 9] = channel & 0xFF
        out[p + 10] = (channel >> 8) & 0xFF
        out[p + 11:p + 15] = 0
        _u64(out, p + 15, log_times[i])
        _u64(out, p + 23, log_times[i])
        out[p + 31:p + 31 + length] = payloads[i]

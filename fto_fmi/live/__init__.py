"""Live estimation on a CAN bus: the arm protocol (DBC codec), cycle assembly, the simulated-arm
transmitter and the listener. Interfaces are python-can's; nothing here depends on which one."""

from .assembler import AssemblerCounters, Cycle, CycleAssembler
from .protocol import (
    alarm_frame,
    decode_alarm,
    default_dbc_path,
    estimate_frames,
    feedback_frames,
    load_dbc,
    truth_frames,
)

__all__ = [
    "AssemblerCounters", "Cycle", "CycleAssembler", "alarm_frame", "decode_alarm", "default_dbc_path",
    "estimate_frames", "feedback_frames", "load_dbc", "truth_frames",
]

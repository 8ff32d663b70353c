"""The simulated arm's CAN protocol: the DBC in package data and encoders for every frame it defines.

Frames (all classic CAN, 8 bytes, standard 11-bit IDs; layouts are in ``fto_fmi/data/arm.dbc``):

- ``JOINT<k>_FEEDBACK`` (0x100 + k, k = 1 … 8): the "MIT mode" actuator reply. Byte 0 motor id; position
  16 bit over ±12.5 rad; velocity 12 bit over ±8 rad/s; torque 12 bit over ±90 N·m (big-endian, unsigned,
  linear); byte 6 temperature (°C + 40); byte 7 error code. Values outside a range saturate at its end.
- ``ARM_TRUTH_A`` / ``ARM_TRUTH_B`` (0x181 / 0x182): ground-truth τ_d of joints 1–4 / 5–8, int16 × 0.005 N·m.
- ``FTO_ESTIMATE_A`` / ``FTO_ESTIMATE_B`` (0x201 / 0x202): estimated τ̂_ext of joints 1–4 / 5–8, same scale.
- ``FTO_ALARM`` (0x080): collision alarm: state (0 none, 1 contact, 2 collision, 3 joint_timeout), joint
  (1-based, 0 none), peak estimate (N·m), bit mask of joints not reporting, rolling counter.

All bit packing is done by cantools from the DBC; this module only picks messages and clamps values.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import can
import numpy as np

from ..can.arm import MAX_JOINTS, PER_GROUP, feedback_message_name
from ..can.dbc import Database, default_dbc_path, load_dbc
from ..errors import LogError, ParameterError

__all__ = ["ALARM_STATES", "MAX_JOINTS", "PER_GROUP", "Database", "alarm_frame", "decode_alarm", "default_dbc_path",
           "estimate_frames", "feedback_frames", "feedback_message_name", "load_dbc", "truth_frames"]

#: Alarm states of ``FTO_ALARM.state``.
ALARM_STATES: dict[str, int] = {"none": 0, "contact": 1, "collision": 2, "joint_timeout": 3}


def _message(db: Database, name: str) -> Any:
    try:
        return db.get_message_by_name(name)
    except KeyError:
        raise LogError(f"DBC has no message {name!r}; use the fto-fmi arm DBC or one that defines it") from None


def _clamped(message: Any, values: dict[str, float]) -> dict[str, float]:
    """The values clipped to each signal's [minimum, maximum] (the actuator saturates, it does not wrap)."""
    out = {}
    for sig in message.signals:
        if sig.name not in values:
            continue
        v = float(values[sig.name])
        if not np.isfinite(v):
            raise ParameterError(f"{message.name}.{sig.name}: value {v} is not finite")
        lo = sig.minimum if sig.minimum is not None else -np.inf
        hi = sig.maximum if sig.maximum is not None else np.inf
        out[sig.name] = min(max(v, lo), hi)
    return out


def _frame(message: Any, values: dict[str, float], t: float) -> can.Message:
    data = message.encode(_clamped(message, values), scaling=True, strict=False)  # clamped above
    return can.Message(timestamp=float(t), arbitration_id=message.frame_id,
                       is_extended_id=message.is_extended_frame, dlc=message.length, data=data)


def _check_joints(name: str, arrays: Sequence[np.ndarray]) -> int:
    n = int(np.shape(arrays[0])[0])
    if not 1 <= n <= MAX_JOINTS:
        raise ParameterError(f"{name}: the arm protocol carries 1 … {MAX_JOINTS} joints, got {n}")
    for arr in arrays:
        if np.shape(arr) != (n,):
            raise ParameterError(f"{name}: every array must have shape ({n},), got {np.shape(arr)}")
    return n


def feedback_frames(db: Database, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, *,
                    temperature: float | Sequence[float] = 30.0,
                    error: int | Sequence[int] = 0) -> list[can.Message]:
    """One ``JOINT<k>_FEEDBACK`` frame per joint, in joint order, stamped ``t`` (s).

    q in rad, q̇ in rad/s, τ in N·m (each [n]); temperature in °C; error codes as in the DBC's value table.
    """
    arrays = [np.asarray(a, dtype=float) for a in (q, qd, tau)]
    n = _check_joints("feedback_frames", arrays)
    temps = np.broadcast_to(np.asarray(temperature, dtype=float), (n,))
    errs = np.broadcast_to(np.asarray(error, dtype=int), (n,))
    frames = []
    for j in range(n):
        msg = _message(db, feedback_message_name(j))
        frames.append(_frame(msg, {"motor_id": j + 1, "position": arrays[0][j], "velocity": arrays[1][j],
                                   "torque": arrays[2][j], "temperature": temps[j],
                                   "error": int(errs[j])}, t))
    return frames


def _grouped_frames(db: Database, t: float, values: np.ndarray, names: Sequence[str],
                    prefix: str, what: str) -> list[can.Message]:
    arr = np.asarray(values, dtype=float)
    n = _check_joints(what, [arr])
    frames = []
    for g in range((n + PER_GROUP - 1) // PER_GROUP):
        msg = _message(db, names[g])
        # joints beyond n in the last group are sent as 0 N·m
        sig = {f"{prefix}_{g * PER_GROUP + i + 1}": (arr[g * PER_GROUP + i] if g * PER_GROUP + i < n else 0.0)
               for i in range(PER_GROUP)}
        frames.append(_frame(msg, sig, t))
    return frames


def truth_frames(db: Database, t: float, tau_d: np.ndarray) -> list[can.Message]:
    """Ground-truth τ_d (N·m, [n]) as ``ARM_TRUTH_A`` (+ ``ARM_TRUTH_B`` when n > 4), stamped t (s)."""
    return _grouped_frames(db, t, tau_d, ("ARM_TRUTH_A", "ARM_TRUTH_B"), "tau_d", "truth_frames")


#: The messages of the estimate, PER_GROUP joints each.
ESTIMATE_MESSAGES = ("FTO_ESTIMATE_A", "FTO_ESTIMATE_B")


def estimate_frames(db: Database, t: float, tau_ext: np.ndarray) -> list[can.Message]:
    """Estimated τ̂_ext (N·m, [n]) as ``FTO_ESTIMATE_A`` (+ ``_B`` when n > 4), stamped t (s)."""
    return _grouped_frames(db, t, tau_ext, ESTIMATE_MESSAGES, "tau_ext", "estimate_frames")


def alarm_frame(db: Database, t: float, state: str, joint: int | None = None, peak: float = 0.0,
                stale_joints: Sequence[int] = (), counter: int = 0, unreliable: bool = False) -> can.Message:
    """The ``FTO_ALARM`` frame: ``state`` (none, contact, collision, joint_timeout), ``joint`` (0-based or
    None), ``peak`` estimate (N·m), 0-based indices of joints not reporting, rolling ``counter`` (mod 256),
    ``unreliable``: the listener lags behind the bus by more than its limit (the state comes late)."""
    if state not in ALARM_STATES:
        raise ParameterError(f"alarm_frame: unknown state {state!r}; choose from {', '.join(ALARM_STATES)}")
    mask = 0
    for j in stale_joints:
        if not 0 <= j < MAX_JOINTS:
            raise ParameterError(f"alarm_frame: joint index {j} outside 0 … {MAX_JOINTS - 1}")
        mask |= 1 << j
    if joint is not None and not 0 <= joint < MAX_JOINTS:
        raise ParameterError(f"alarm_frame: joint index {joint} outside 0 … {MAX_JOINTS - 1}")
    message = _message(db, "FTO_ALARM")
    values: dict[str, float] = {"state": ALARM_STATES[state], "joint": 0 if joint is None else joint + 1,
                                "peak": peak, "stale_mask": mask, "counter": counter % 256}
    if any(sig.name == "unreliable" for sig in message.signals):  # (a DBC of before the flag lacks it)
        values["unreliable"] = int(bool(unreliable))
    return _frame(message, values, t)


def decode_alarm(db: Database, msg: can.Message) -> dict[str, object]:
    """An ``FTO_ALARM`` frame back as {state (name), joint (0-based or None), peak (N·m), stale_joints, counter,
    unreliable}."""
    raw = _message(db, "FTO_ALARM").decode(bytes(msg.data), decode_choices=False)
    names = {v: k for k, v in ALARM_STATES.items()}
    mask = int(raw["stale_mask"])
    return {"state": names.get(int(raw["state"]), str(raw["state"])),
            "joint": None if int(raw["joint"]) == 0 else int(raw["joint"]) - 1,
            "peak": float(raw["peak"]), "stale_joints": [j for j in range(MAX_JOINTS) if mask >> j & 1],
            "counter": int(raw["counter"]), "unreliable": bool(int(raw.get("unreliable", 0)))}

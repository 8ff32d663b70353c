"""``can.Message`` objects made fast: every field given positionally, without ``Message.__init__``'s keyword
handling and data conversion (about three quarters of its cost), where python-can's ``Message`` has exactly
the fields this module sets (its ``__slots__``); under another python-can version with other fields, its
own constructor is used."""

from __future__ import annotations

from can import Message
from can.typechecking import Channel

#: The attributes of a :class:`can.Message` (its ``__slots__``) :func:`new_message` sets.
MESSAGE_FIELDS = frozenset({"arbitration_id", "bitrate_switch", "channel", "data", "dlc", "error_state_indicator",
                            "is_error_frame", "is_extended_id", "is_fd", "is_remote_frame", "is_rx", "timestamp"})
#: Whether :func:`new_message` may fill the slots itself (python-can's Message has exactly these fields).
FAST = set(getattr(Message, "__slots__", ())) - {"__weakref__"} == MESSAGE_FIELDS
_new = object.__new__


def new_message(timestamp: float, arbitration_id: int, is_extended_id: bool, is_remote_frame: bool,
                is_error_frame: bool, channel: Channel | None, dlc: int, data: bytearray, is_fd: bool, is_rx: bool,
                bitrate_switch: bool, error_state_indicator: bool) -> Message:
    """A :class:`can.Message` with these fields (``data`` used as given: a bytearray the message then owns)."""
    if not FAST:
        return Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=is_extended_id,
                       is_remote_frame=is_remote_frame, is_error_frame=is_error_frame, channel=channel, dlc=dlc,
                       data=data, is_fd=is_fd, is_rx=is_rx, bitrate_switch=bitrate_switch,
                       error_state_indicator=error_state_indicator)
    msg = _new(Message)
    msg.timestamp = timestamp
    msg.arbitration_id = arbitration_id
    msg.is_extended_id = is_extended_id
    msg.is_remote_frame = is_remote_frame
    msg.is_error_frame = is_error_frame
    msg.channel = channel
    msg.dlc = dlc
    msg.data = data
    msg.is_fd = is_fd
    msg.is_rx = is_rx
    msg.bitrate_switch = bitrate_switch
    msg.error_state_indicator = error_state_indicator
    return msg

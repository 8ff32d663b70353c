"""Joint map: which CAN message/signal gives each joint's position, velocity, effort (and ground truth).

A small TOML file (the simulated arm's is ``fto_fmi/data/arm_joint_map.toml``)::

    dbc = "arm.dbc"                 # optional: the DBC, relative to this file
    [[joint]]
    name = "joint1"
    position = { message = "JOINT1_FEEDBACK", signal = "position" }            # rad
    velocity = { message = "JOINT1_FEEDBACK", signal = "velocity" }            # rad/s (optional)
    effort   = { message = "JOINT1_FEEDBACK", signal = "torque", kind = "torque" }   # N·m
    truth    = { message = "ARM_TRUTH_A", signal = "tau_d_1" }                 # N·m (optional)

``message`` is a DBC message name or a frame ID (integer, e.g. ``0x101``). Every signal accepts ``sign``
(+1 / −1), ``scale`` (multiplier, e.g. 0.0174533 for degrees) and ``offset`` (SI units):
``SI = sign · scale · decoded + offset``. Effort given as motor current (``kind = "current"``, A) also
needs ``torque_constant`` (N·m/A, at the motor) and ``gear_ratio`` (output/motor, ≥ 1 for a reducer):
``τ = sign · scale · current · torque_constant · gear_ratio + offset``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import LogError

#: Fields of a joint entry that name a signal; ``truth`` and ``velocity`` are optional.
FIELDS: tuple[str, ...] = ("position", "velocity", "effort", "truth")
_REQUIRED = ("position", "effort")
_SIGNAL_KEYS = {"message", "signal", "sign", "scale", "offset", "kind", "torque_constant", "gear_ratio"}


@dataclass(frozen=True)
class SignalRef:
    """One mapped signal: message (name or frame ID), signal name and the affine map to SI units."""

    message: str | int
    signal: str
    sign: float = 1.0
    scale: float = 1.0
    offset: float = 0.0
    kind: str = "value"             #: "value", or for effort "torque" / "current"
    torque_constant: float = 1.0    #: N·m/A at the motor (current effort only)
    gear_ratio: float = 1.0         #: output/motor (current effort only)

    @property
    def gain(self) -> float:
        """Multiplier from decoded value to SI: sign · scale (· torque constant · gear ratio for current)."""
        g = self.sign * self.scale
        if self.kind == "current":
            g *= self.torque_constant * self.gear_ratio
        return g

    def to_si(self, value: float) -> float:
        """The decoded signal value in SI units (rad, rad/s, N·m)."""
        return self.gain * value + self.offset


@dataclass(frozen=True)
class JointEntry:
    """One joint of the map."""

    name: str
    position: SignalRef
    effort: SignalRef
    velocity: SignalRef | None = None
    truth: SignalRef | None = None

    def signals(self) -> Iterator[tuple[str, SignalRef]]:
        """(field, signal) for every mapped field, in the order of :data:`FIELDS`."""
        for name in FIELDS:
            ref = getattr(self, name)
            if ref is not None:
                yield name, ref


@dataclass(frozen=True)
class JointMap:
    """The joints of a CAN log or bus, in order, with the DBC they refer to (if the file names one)."""

    joints: tuple[JointEntry, ...]
    source: str = "<memory>"
    dbc_path: Path | None = None
    meta: dict[str, object] = field(default_factory=dict, compare=False)

    # ----------------------------------------------------------------- loading
    @classmethod
    def load(cls, path: str | Path) -> JointMap:
        """Read a joint-map TOML file; malformed content is a LogError naming the file and the joint."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise LogError(f"{path}: joint map not found; pass an existing .toml file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise LogError(f"{path}: cannot read joint map ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise LogError(f"{path}: not valid TOML ({exc}); fix the joint map") from None
        return cls.from_dict(data, source=str(path), base=path.parent)

    @classmethod
    def default(cls) -> JointMap:
        """The simulated arm's map (2 joints, packaged ``arm_joint_map.toml`` on ``arm.dbc``)."""
        ref = resources.files("fto_fmi").joinpath("data", "arm_joint_map.toml")
        return cls.load(Path(str(ref)))

    @classmethod
    def mit_arm(cls, joint_names: Sequence[str], truth: bool = True) -> JointMap:
        """The map of an n-joint arm (n ≤ 8) on the packaged DBC: joint k on ``JOINT<k>_FEEDBACK``,
        truth on ``ARM_TRUTH_A/B`` (what ``sim-arm`` sends for a robot with these joint names)."""
        from ..live.protocol import MAX_JOINTS, PER_GROUP, default_dbc_path, feedback_message_name

        if not 1 <= len(joint_names) <= MAX_JOINTS:
            raise LogError(f"mit_arm: the arm protocol carries 1 … {MAX_JOINTS} joints, got {len(joint_names)}")
        joints = []
        for j, name in enumerate(joint_names):
            fb = feedback_message_name(j)
            group = "ARM_TRUTH_A" if j < PER_GROUP else "ARM_TRUTH_B"
            joints.append(JointEntry(
                name=str(name), position=SignalRef(fb, "position"), velocity=SignalRef(fb, "velocity"),
                effort=SignalRef(fb, "torque", kind="torque"),
                truth=SignalRef(group, f"tau_d_{j + 1}") if truth else None))
        jm = cls(tuple(joints), source=f"<mit_arm {len(joints)} joints>", dbc_path=default_dbc_path())
        jm._check_names()
        return jm

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<memory>", base: Path | None = None) -> JointMap:
        """A map from parsed TOML content; ``base`` resolves a relative ``dbc`` path."""
        unknown = set(data) - {"dbc", "joint"}
        if unknown:
            raise LogError(f"{source}: unknown top-level key(s) {sorted(unknown)}; expected 'dbc' and [[joint]]")
        entries = data.get("joint")
        if not isinstance(entries, list) or not entries:
            raise LogError(f"{source}: no [[joint]] entries; add one per joint")
        joints = tuple(_joint(entry, i, source) for i, entry in enumerate(entries))
        dbc = data.get("dbc")
        dbc_path = None
        if dbc is not None:
            if not isinstance(dbc, str):
                raise LogError(f"{source}: 'dbc' must be a path string, got {dbc!r}")
            dbc_path = Path(dbc) if base is None or Path(dbc).is_absolute() else base / dbc
        jm = cls(joints, source=source, dbc_path=dbc_path)
        jm._check_names()
        return jm

    def _check_names(self) -> None:
        names = self.joint_names
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise LogError(f"{self.source}: duplicate joint name(s) {dup}; joint names must be unique")

    # ------------------------------------------------------------------- views
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in map order."""
        return tuple(j.name for j in self.joints)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def has_velocity(self) -> bool:
        """True when every joint maps a velocity signal."""
        return all(j.velocity is not None for j in self.joints)

    @property
    def has_truth(self) -> bool:
        """True when every joint maps a ground-truth signal."""
        return all(j.truth is not None for j in self.joints)

    def validate(self, db: Any) -> None:
        """Check every mapped message and signal exists in the cantools database ``db``; a missing one is a
        LogError naming the joint, the message/signal and this joint-map file."""
        if any((j.velocity is None) != (self.joints[0].velocity is None) for j in self.joints):
            raise LogError(f"{self.source}: velocity is mapped for some joints only; map it for all or none")
        for joint in self.joints:
            for fname, ref in joint.signals():
                msg = find_message(db, ref.message)
                if msg is None:
                    raise LogError(f"{self.source}: joint {joint.name!r} {fname}: message "
                                   f"{_show(ref.message)} is not in the DBC; fix the joint map or the DBC")
                if ref.signal not in {s.name for s in msg.signals}:
                    raise LogError(f"{self.source}: joint {joint.name!r} {fname}: signal {ref.signal!r} is not "
                                   f"in message {msg.name} of the DBC; fix the joint map or the DBC")


def find_message(db: Any, message: str | int) -> Any | None:
    """The cantools message for a name or frame ID, or None."""
    try:
        if isinstance(message, int):
            return db.get_message_by_frame_id(message)
        return db.get_message_by_name(message)
    except KeyError:
        return None


def _show(message: str | int) -> str:
    return f"0x{message:X}" if isinstance(message, int) else repr(message)


def _joint(entry: object, index: int, source: str) -> JointEntry:
    where = f"{source}: joint {index + 1}"
    if not isinstance(entry, Mapping):
        raise LogError(f"{where}: each [[joint]] must be a table")
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise LogError(f"{where}: missing 'name'")
    where = f"{source}: joint {name!r}"
    unknown = set(entry) - {"name", *FIELDS}
    if unknown:
        raise LogError(f"{where}: unknown key(s) {sorted(unknown)}; expected name, {', '.join(FIELDS)}")
    refs: dict[str, SignalRef | None] = {}
    for fname in FIELDS:
        raw = entry.get(fname)
        if raw is None:
            if fname in _REQUIRED:
                raise LogError(f"{where}: missing '{fname}' (a table with message and signal)")
            refs[fname] = None
            continue
        refs[fname] = _signal(raw, f"{where} {fname}", effort=fname == "effort")
    return JointEntry(name=name, position=refs["position"], effort=refs["effort"],  # type: ignore[arg-type]
                      velocity=refs["velocity"], truth=refs["truth"])


def _number(raw: Mapping[str, Any], key: str, default: float, where: str) -> float:
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise LogError(f"{where}: '{key}' must be a number, got {value!r}")
    return float(value)


def _signal(raw: object, where: str, effort: bool) -> SignalRef:
    if not isinstance(raw, Mapping):
        raise LogError(f"{where}: must be a table like {{ message = \"NAME\", signal = \"NAME\" }}")
    unknown = set(raw) - _SIGNAL_KEYS
    if unknown:
        raise LogError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {', '.join(sorted(_SIGNAL_KEYS))}")
    message = raw.get("message")
    if isinstance(message, bool) or not isinstance(message, str | int) or message == "":
        raise LogError(f"{where}: 'message' must be a message name or a frame ID")
    signal = raw.get("signal")
    if not isinstance(signal, str) or not signal:
        raise LogError(f"{where}: 'signal' must be a signal name")
    kind = raw.get("kind", "torque" if effort else "value")
    allowed = ("torque", "current") if effort else ("value",)
    if kind not in allowed:
        raise LogError(f"{where}: kind {kind!r} not allowed here; use {' or '.join(allowed)}")
    sign = _number(raw, "sign", 1.0, where)
    if sign not in (1.0, -1.0):
        raise LogError(f"{where}: 'sign' must be 1 or -1, got {sign}")
    ref = SignalRef(message=message, signal=signal, sign=sign, scale=_number(raw, "scale", 1.0, where),
                    offset=_number(raw, "offset", 0.0, where), kind=kind,
                    torque_constant=_number(raw, "torque_constant", 1.0, where),
                    gear_ratio=_number(raw, "gear_ratio", 1.0, where))
    if kind == "current" and ("torque_constant" not in raw or "gear_ratio" not in raw):
        raise LogError(f"{where}: effort as current needs 'torque_constant' (N·m/A) and 'gear_ratio'")
    if kind == "current" and not (ref.torque_constant > 0 and ref.gear_ratio > 0):
        raise LogError(f"{where}: torque_constant and gear_ratio must be > 0")
    if (kind != "current") and ("torque_constant" in raw or "gear_ratio" in raw):
        raise LogError(f"{where}: torque_constant/gear_ratio apply only to kind = \"current\"")
    return ref

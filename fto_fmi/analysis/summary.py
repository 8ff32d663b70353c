"""The per-log summary as typed data, and its strict JSON form (``summary.json``).

Every class here is a plain dataclass; :func:`to_json_data` turns one into JSON-ready data (dicts in field
order, NaN/Inf as null; in one orjson pass, equal to the recursive walk :func:`walk_json_data`) and
:func:`from_json_data` reads it back (used by ``--resume`` and the fleet table, which read the summaries of
logs done earlier). Times in s, torques in N·m (N for a prismatic joint).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import orjson

#: A JSON-ready value as the logs' readers and the observers describe themselves (kept as is).
JsonDict = dict[str, Any]

T = TypeVar("T")


@dataclass
class LevelScore:
    """Detection of the reference episodes at one level (contact or collision) on one joint."""

    episodes: int
    detected: int
    missed: int
    false_alarms: int
    #: s per episode (None: missed), cut at MAX_LISTED entries; the other figures cover all
    delays: list[float | None]
    mean_delay: float | None
    median_delay: float | None
    max_delay: float | None


@dataclass
class EpisodeSettling:
    """Settling of one observer's estimate around one reference episode (s; band in N·m)."""

    onset: float
    end: float | None
    peak: float
    settling_time: float | None
    release_time: float | None
    band: float


@dataclass
class JointSummary:
    """One observer on one joint: events per level, and the scores when the log has a reference torque."""

    #: level ("contact", "collision") → number of events
    events: dict[str, int]
    #: robust σ (1.4826·MAD) of τ̂_ext on the detector's lead-in, N·m: the noise floor, reference or not
    lead_in_noise: float | None = None
    rmse: float | None = field(default=None, metadata={"reference": True})
    peak_error: float | None = field(default=None, metadata={"reference": True})
    noise_std: float | None = field(default=None, metadata={"reference": True})
    settling_time_median: float | None = field(default=None, metadata={"reference": True})
    release_time_median: float | None = field(default=None, metadata={"reference": True})
    episodes: list[EpisodeSettling] | None = field(default=None, metadata={"reference": True})
    #: level → score
    detection: dict[str, LevelScore] | None = field(default=None, metadata={"reference": True})


@dataclass
class ObserverSummary:
    """One observer over the log: parameters, thresholds, warnings, per-joint figures, events."""

    params: JsonDict
    thresholds: JsonDict | None
    armed_at: float | None
    warnings: list[str]
    joints: dict[str, JointSummary]
    events_total: int
    #: Event.to_dict() of the first MAX_LISTED events
    events: list[JsonDict]


@dataclass
class RobotInfo:
    """The robot model the log was analysed with."""

    class_: str = field(metadata={"json": "class"})
    joints: list[str]
    preset: str | None
    urdf: str | None
    model: str


@dataclass
class ResetAt:
    """A reset of the observers (a gap or restart the reader marked)."""

    t: float
    sample: int


@dataclass
class Resets:
    """The log's resets (the first MAX_LISTED listed) and how they are scored."""

    count: int
    resettle_s: float
    at: list[ResetAt]
    scores: str


@dataclass
class ReadReport:
    """The reader's counters and warnings."""

    counters: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    source: str | None = field(default=None, metadata={"omit_none": True})
    info: JsonDict | None = field(default=None, metadata={"omit_none": True})


@dataclass
class InputStamp:
    """What identifies an input's content: its size (bytes) and a checksum (``sha256:<hex>`` of the
    bytes, or the store's own tag, e.g. ``etag:<tag>``); with the options' fingerprint it decides
    ``--resume``."""

    size: int
    checksum: str


@dataclass
class LogSummary:
    """One log's ``summary.json``."""

    log: str | None
    name: str
    source: str
    samples: int
    joints: list[str]
    units: dict[str, str]
    resets: Resets
    time_span: list[float]
    rate_hz: float | None
    robot: RobotInfo
    model_fit: JsonDict | None
    backend: str
    reference: bool
    reference_episodes_total: int
    reference_episodes: list[JsonDict]
    read_report: ReadReport
    observers: dict[str, ObserverSummary]
    #: files of the log's output folder (filled in when written)
    outputs: list[str] = field(default_factory=list)
    #: the input's size and checksum (None for in-memory samples)
    input: InputStamp | None = field(default=None, metadata={"omit_none": True})
    #: :meth:`~fto_fmi.analysis.options.AnalyzeOptions.fingerprint` of the options used
    options_fingerprint: str | None = field(default=None, metadata={"omit_none": True})

    @property
    def duration(self) -> float:
        """Span of the analysed samples, s."""
        return float(self.time_span[1] - self.time_span[0])

    def warnings(self) -> list[str]:
        """Every distinct warning: reader, model fit, detection (the same for all observers: once)."""
        out = list(self.read_report.warnings)
        out += [str(w) for w in (self.model_fit or {}).get("warnings", [])]
        for obs in self.observers.values():
            out += [w for w in obs.warnings if w not in out]
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready data of ``summary.json``."""
        data: dict[str, Any] = json_data(self)
        return data

    def to_json(self) -> str:
        """Strict, indented JSON text (NaN/Inf written as null)."""
        return dump_json(self)

    @classmethod
    def from_json(cls, text: str) -> LogSummary:
        """The summary of a ``summary.json`` text."""
        return from_json_data(cls, json.loads(text))


#: The classes with fields marked ``reference`` (left out of a log without a reference torque).
REFERENCE_CLASSES: tuple[type, ...] = (JointSummary,)


# ------------------------------------------------------------------ JSON form

def _json_name(f: dataclasses.Field[Any]) -> str:
    return str(f.metadata.get("json", f.name))


def to_json_data(obj: object, reference: bool = True) -> Any:
    """JSON-ready data of ``obj`` (as :func:`walk_json_data` gives it): a dataclass through orjson in one
    pass (:func:`json_data`), anything else, or ``reference=False``, by the walk."""
    if reference and dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_data(obj)
    return walk_json_data(obj, reference)


def walk_json_data(obj: object, reference: bool = True) -> Any:
    """JSON-ready data of ``obj`` by a recursive walk: dataclasses as dicts in field order (fields marked
    ``reference`` left out when ``reference`` is False, fields marked ``omit_none`` left out when None),
    numpy values as Python data, non-finite floats as None; anything else as it is. The reference the
    one-pass forms (:func:`json_data`, :func:`fast_json_text`) equal."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if isinstance(obj, LogSummary):
            reference = obj.reference
        out: dict[str, Any] = {}
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if (f.metadata.get("reference") and not reference) or (f.metadata.get("omit_none") and value is None):
                continue
            out[_json_name(f)] = walk_json_data(value, reference)
        return out
    if isinstance(obj, dict):
        return {str(k): walk_json_data(v, reference) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [walk_json_data(v, reference) for v in obj]
    if isinstance(obj, np.ndarray):
        return walk_json_data(obj.tolist(), reference)
    if isinstance(obj, np.generic):
        return walk_json_data(obj.item(), reference)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dump_json(obj: object) -> str:
    """Strict, indented JSON text of ``obj`` (dataclasses as in :func:`to_json_data`; NaN/Inf as null).

    In one pass through orjson (:func:`fast_json_text`); what orjson cannot take (an integer beyond 64 bits,
    a non-string key, a lone surrogate, an unknown type) goes the walk of :func:`walk_json_data` and
    ``json.dumps``, whose text the fast pass reproduces byte for byte."""
    try:
        return fast_json_text(obj)
    except (TypeError, ValueError, orjson.JSONEncodeError):
        return slow_json_text(obj)


def slow_json_text(obj: object) -> str:
    """:func:`dump_json`'s text by the recursive walk (:func:`walk_json_data`) and the standard library's
    (pure-Python, indented) encoder: the reference the fast pass equals."""
    return json.dumps(walk_json_data(obj), indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def json_data(obj: object) -> Any:
    """:func:`walk_json_data` of ``obj`` through orjson (its text read back: the same values, floats exact)
    where orjson takes it, else by the walk. (Where the walk would hand an object on as it is and orjson
    has a form of its own for it — an Enum, a UUID — this gives orjson's; such a summary's JSON text could
    not be written either way.)"""
    try:
        return orjson.loads(_orjson_bytes(obj, 0))
    except (TypeError, ValueError, orjson.JSONEncodeError):
        return walk_json_data(obj)


@functools.cache
def _field_plan(cls: type) -> tuple[tuple[str, str, bool, bool], ...]:
    """Per field of the dataclass ``cls``: (attribute, JSON name, marked ``reference``, marked ``omit_none``)."""
    return tuple((f.name, _json_name(f), bool(f.metadata.get("reference")), bool(f.metadata.get("omit_none")))
                 for f in dataclasses.fields(cls))


def _fields_dict(obj: object, reference: bool) -> dict[str, Any]:
    """The dataclass ``obj`` as :func:`to_json_data` lays it out one level deep (values left to orjson)."""
    out: dict[str, Any] = {}
    # (the ignores here and in from_json_data: a class is hashable, but mypy checks a type[...] argument of an
    # lru_cache function against Hashable through the unbound object.__hash__ and rejects it)
    for attr, key, ref_only, omit_none in _field_plan(type(obj)):  # type: ignore[arg-type]
        value = getattr(obj, attr)
        if (ref_only and not reference) or (omit_none and value is None):
            continue
        out[key] = value
    return out


def _log_dict(summary: LogSummary) -> dict[str, Any]:
    """A :class:`LogSummary` one level deep, its observers' joints laid out with its ``reference`` flag (the
    only fields that depend on it are :class:`JointSummary`'s: see :data:`REFERENCE_CLASSES`)."""
    reference = bool(summary.reference)
    out = _fields_dict(summary, reference)
    if not reference:
        observers = {}
        for name, obs in summary.observers.items():
            od = _fields_dict(obs, reference) if dataclasses.is_dataclass(obs) else obs
            if isinstance(od, dict) and isinstance(od.get("joints"), dict):
                od["joints"] = {jn: _fields_dict(js, reference) if isinstance(js, JointSummary) else js
                                for jn, js in od["joints"].items()}
            observers[name] = od
        out["observers"] = observers
    return out


def _orjson_default(obj: object) -> Any:
    """What orjson hands back: a dataclass (``OPT_PASSTHROUGH_DATACLASS``), a NumPy array or scalar."""
    if isinstance(obj, LogSummary):
        return _log_dict(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _fields_dict(obj, True)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _orjson_bytes(obj: object, option: int) -> bytes:
    # (datetimes to the hook too, which refuses them: the walk hands them on as they are)
    return orjson.dumps(obj, default=_orjson_default,
                        option=option | orjson.OPT_PASSTHROUGH_DATACLASS | orjson.OPT_PASSTHROUGH_DATETIME)


#: Bytes of a JSON number.
_NUMBER_BYTES = frozenset(b"0123456789.eE+-")
_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?")
#: Where orjson's float text differs from Python's ``repr`` (the same shortest digits): an exponent below
#: -4 (orjson 1e-7, Python 1e-07) and the decade [1e-5, 1e-4) (orjson 0.00001, Python 1e-05).
_FLOAT_MARKERS = (b"e-", b"0.0000")


def _is_value(raw: bytes, a: int, b: int) -> bool:
    """Whether raw[a:b] is a whole value of the indented text: after a key's ": " or alone on its line
    (an array item), then an optional comma and the line's end. A string's content never is: it holds no
    raw line break, and its closing quote follows it."""
    after = raw[b:b + 2]
    if not (after[:1] in (b"", b"\n") or (after[:1] == b"," and after[1:2] in (b"", b"\n"))):
        return False
    if raw[max(a - 2, 0):a] == b": ":
        return True
    line = raw.rfind(b"\n", 0, a) + 1
    return raw[line:a].strip(b" ") == b""


def _python_floats(raw: bytes) -> bytes:
    """orjson's indented text with every float written as Python's ``repr`` writes it (what ``json.dumps``
    writes); found by the markers where the two differ (``bytes.find``: no scan per byte in Python)."""
    spans: dict[int, int] = {}
    for marker in _FLOAT_MARKERS:
        i = raw.find(marker)
        while i >= 0:
            a, b = i, i + len(marker)
            while a > 0 and raw[a - 1] in _NUMBER_BYTES:
                a -= 1
            while b < len(raw) and raw[b] in _NUMBER_BYTES:
                b += 1
            if _NUMBER.fullmatch(raw, a, b) and _is_value(raw, a, b):
                spans[a] = b
            i = raw.find(marker, b)
    if not spans:
        return raw
    parts, at = [], 0
    for a in sorted(spans):
        b = spans[a]
        parts += [raw[at:a], repr(float(raw[a:b])).encode()]
        at = b
    parts.append(raw[at:])
    return b"".join(parts)


def fast_json_text(obj: object) -> str:
    """:func:`slow_json_text`'s text in one orjson pass (dataclasses through :func:`_orjson_default`), the
    floats rewritten as Python writes them; raises what orjson raises on what it cannot take."""
    return _python_floats(_orjson_bytes(obj, orjson.OPT_INDENT_2)).decode("utf-8") + "\n"


def _convert(tp: Any, value: Any) -> Any:
    """``value`` (JSON data) as type ``tp`` (dataclasses, list[X], dict[str, X], X | None, plain types)."""
    if value is None or tp is Any:  # (Any: as it is, which the steps below would also give, slower)
        return value
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(options[0], value) if len(options) == 1 else value
    if origin is list:
        (item,) = typing.get_args(tp)
        return [_convert(item, v) for v in value]
    if origin is dict:
        _, item = typing.get_args(tp)
        return {k: _convert(item, v) for k, v in value.items()}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_json_data(tp, value)
    if tp is float and isinstance(value, int):
        return float(value)
    return value


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, resolved once per class (~15 ms each time otherwise: the string
    annotations are evaluated anew)."""
    return typing.get_type_hints(cls)


def from_json_data(cls: type[T], data: dict[str, Any]) -> T:
    """An instance of the dataclass ``cls`` from its :func:`to_json_data` form (missing fields: defaults)."""
    hints = _type_hints(cls)  # type: ignore[arg-type]  # (see _fields_dict)
    kwargs = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]  # T is a dataclass (not expressible)
        key = _json_name(f)
        if key in data:
            kwargs[f.name] = _convert(hints[f.name], data[key])
    return cls(**kwargs)

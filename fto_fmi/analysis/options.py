"""How a log is analysed: :class:`AnalyzeOptions` (everything besides the paths) and the defaults."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from ..detect import DetectorConfig
from ..pipeline import Backend

#: Observers analysed when none are named: the paper's FTO and the two it is compared with most closely.
DEFAULT_OBSERVERS: tuple[str, ...] = ("FTO", "ESO", "GMO")

#: Per-event and per-episode lists in summary.json stop after this many entries (all are in events.csv;
#: counts, means and medians cover all).
MAX_LISTED = 100

#: A callback told a count of samples (read, or estimated so far).
Progress = Callable[[int], None]


def default_backend() -> Backend:
    """The compiled ``core``: it is built at install, and a missing or stale build is a clear CoreError
    (never a silent switch to the 100× slower NumPy reference; ask for that with ``--backend reference``)."""
    return "core"


@dataclass(frozen=True)
class AnalyzeOptions:
    """Everything ``analyze`` needs besides the paths (picklable, so worker processes get a copy).

    ``ref_level``: |τ_ext| (N·m) where a reference episode starts; ``grace``: s after an episode's end an
    event still counts as its detection; settling band = max(``settle_fraction`` · |episode peak|,
    ``settle_sigmas`` · noise σ of the error).
    """

    observers: tuple[str, ...] = DEFAULT_OBSERVERS
    #: observer name → parameters (gain name → one value or one per joint, ``alpha``); others: defaults
    params: dict[str, dict[str, object]] = field(default_factory=dict)
    robot: str | None = None
    urdf: str | None = None
    robot_params: str | None = None
    joints: tuple[str, ...] | None = None
    joint_map: str | None = None
    #: CAN logs: the DBC decoding the frames (default: the joint map's, else the packaged arm DBC)
    dbc: str | None = None
    #: Hz; CAN logs: the arm's nominal cycle rate, sample times on its grid as ``listen --rate`` puts them
    rate: float | None = None
    topic: str | None = None
    allow_truncated: bool = False
    #: ROS 2 records: "auto" (header stamps, checked against the log time), "stamp" or "log"
    clock: str = "auto"
    #: s; a longer interval between samples re-initialises observers and detectors (None: 5 periods)
    max_gap: float | None = None
    start: float | None = None
    end: float | None = None
    backend: Backend | None = None
    max_step: float | None = None
    detection: DetectorConfig = field(default_factory=DetectorConfig)
    ref_level: float = 0.1
    grace: float = 0.2
    settle_fraction: float = 0.05
    settle_sigmas: float = 4.0
    plots: bool = True
    #: file format of the figures: png, svg or pdf
    plot_format: str = "png"
    parquet: bool = True
    #: estimates.csv (a 10⁸-sample log's is ~15 GB: ``--no-csv`` keeps the Parquet file only)
    csv: bool = True
    overlay: bool = True
    #: report.html per log (and index.html for the run)
    report: bool = True
    #: "auto" (an MCAP file of 1 GiB or more is analysed in chunks), "always" or "never"
    #: (:mod:`fto_fmi.analysis.chunked`)
    chunked: str = "auto"
    #: samples per chunk of the chunked analysis
    chunk_rows: int = 1 << 16

    def describe(self) -> dict[str, object]:
        """JSON-ready options (what the summary records about how it was made)."""
        out = asdict(self)
        detection = self.detection.describe()
        if self.detection.thresholds is not None:
            detection["explicit"] = self.detection.thresholds.describe()
        out["detection"] = detection
        out["backend"] = self.backend or default_backend()
        return out

    def fingerprint(self) -> str:
        """SHA-256 (hex) of :meth:`describe`: equal fingerprints, equal analyses of the same input."""
        from .summary import to_json_data

        text = json.dumps(to_json_data(self.describe()), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

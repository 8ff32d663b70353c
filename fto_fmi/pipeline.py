"""The one path through the house: JointSamples → robot terms → observer core → estimates (+ metrics).

``estimate()`` is what ``reproduce``, ``analyze`` and the tests call; :class:`StreamingEstimator` is its
sample-by-sample twin for the live listener, over the same core state and the same robot terms.
Robot terms are computed in chunks so memory stays bounded on long records.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .errors import ParameterError, SampleError
from .observers import Observer, ReferenceStream, compute_terms, make_observer
from .observers.discrete import check_max_step
from .observers.terms import Family, ObserverTerms, terms_from_arrays
from .robots.base import RobotModel
from .sample_step import MAX_OBSERVERS, SampleStep, c_terms_of
from .samples import JointSamples

Backend = Literal["core", "reference"]

#: Re-settling time (s) after a reset (a gap or restart the source marked): the observers start afresh
#: there (z₁ = measured state, z₂ = 0), and with the paper's gains (poles near 100 rad/s) they settle
#: within ~50 ms; detection is off and the scores leave the span out (the same time detection skips at
#: the start of a record, :attr:`fto_fmi.detect.DetectorConfig.skip`).
RESETTLE = 0.05

#: Samples per chunk of robot terms (bounds memory: a 7-DOF chunk of M and M⁻¹ is ~50 MB).
CHUNK = 1 << 16


def make_stream(observer: Observer, max_step: float | None = None, backend: Backend = "core"):  # noqa: ANN201
    """A streaming observer (``step(row)``, ``run(terms)``, ``reset()``) on the chosen backend."""
    if backend == "reference":
        return ReferenceStream(observer, max_step)
    if backend == "core":
        from . import core  # compiled C core; imported on use
        return core.Stream(observer, max_step)
    raise ParameterError(f"unknown backend {backend!r}; choose 'core' or 'reference'")


def build_observers(specs: Sequence[str] | Mapping[str, Mapping[str, object]], n: int) -> list[Observer]:
    """Observers from names (default parameters) or a mapping name → parameters."""
    if isinstance(specs, Mapping):
        return [make_observer(name, n, **dict(params)) for name, params in specs.items()]
    return [make_observer(name, n) for name in specs]


def check_joints(robot: RobotModel, samples: JointSamples) -> JointSamples:
    """The samples in the robot's joint order; a mismatch is an error naming both lists."""
    if set(robot.joint_names) - set(samples.joint_names):
        raise SampleError(
            f"{samples.source}: joint names {list(samples.joint_names)} do not match the robot's "
            f"{list(robot.joint_names)}"
        )
    return samples.reorder(robot.joint_names)


def resettle_mask(samples: JointSamples, span: float = RESETTLE) -> np.ndarray:
    """[N] bool: samples within ``span`` s after a reset of ``samples.meta["resets"]`` (the re-settling)."""
    mask = np.zeros(len(samples), dtype=bool)
    for i in samples.reset_indices().tolist():
        stop = int(np.searchsorted(samples.t, samples.t[i] + span, side="left"))
        mask[i:stop] = True
    return mask


@dataclass
class Estimates:
    """τ̂_ext per observer (name → [N, n], N·m) on the samples' time base, with metrics when a reference exists."""

    samples: JointSamples
    tau_ext: dict[str, np.ndarray]
    params: dict[str, dict[str, object]]
    metrics: dict[str, dict[str, list[float]]] = field(default_factory=dict)


def estimate(samples: JointSamples, robot: RobotModel, observers: Iterable[Observer], *,
             backend: Backend = "core", max_step: float | None = None, chunk: int = CHUNK,
             score_window: tuple[float, float] | None = None,
             progress: Callable[[int], None] | None = None, threads: bool = True) -> Estimates:
    """Run every observer over ``samples`` (joints mapped to the robot by name), re-initialised at the
    source's resets (``samples.meta["resets"]``); score against the reference torque when there is one
    (the :data:`RESETTLE` s after each reset left out).
    ``progress(k)`` is told the samples done, per chunk. ``threads``: on the compiled core, each observer
    in a thread of its own beside the robot terms (see :func:`_run_in_threads`); False: one after the
    other (where other work keeps the cores busy, e.g. a batch worker). The same numbers either way."""
    from .metrics import NOISE_START, error_scores, quiet_mask, window_mask

    samples = check_joints(robot, samples)
    observers = list(observers)
    max_step = check_max_step(max_step)
    for obs in observers:
        if obs.n != robot.n:
            raise ParameterError(f"{obs.name} was made for {obs.n} joints, the robot has {robot.n}")
    families = {obs.family for obs in observers}
    streams = [make_stream(obs, max_step, backend) for obs in observers]
    out = {obs.name: np.empty((len(samples), robot.n)) for obs in observers}
    resets = set(samples.reset_indices().tolist())
    bounds = sorted(set(range(0, len(samples), chunk)) | resets | {len(samples)})
    spans = list(zip(bounds[:-1], bounds[1:], strict=True))
    ref = samples.tau_ext_ref
    if backend == "core" and threads:
        _run_in_threads(samples, robot, observers, streams, families, out, spans, resets, progress)
    else:
        for start, stop in spans:
            if start in resets:  # the source saw a restart or a gap here: start afresh, as the listener does
                for stream in streams:
                    stream.reset()
            block = samples.take(slice(start, stop))
            terms = compute_terms(robot, block, families)
            for obs, stream in zip(observers, streams, strict=True):
                run_into(stream, terms, out[obs.name][start:stop])
            if progress is not None:
                progress(len(block))
    result = Estimates(samples, out, {obs.name: obs.describe() for obs in observers})
    if ref is not None:  # scored outside the re-settling after each reset (see RESETTLE)
        mask = window_mask(samples.t, score_window) & ~resettle_mask(samples)
        t = samples.t
        quiet = quiet_mask(ref, t) & (t >= t[0] + NOISE_START)  # residual_noise_std's samples, once
        # one estimate after the other, also with threads: each call holds ~4 error arrays of the record's
        # size (3 at once would raise the peak RSS by ~50 MB at 10^6 samples for ~0.1 s of wall)
        scores = [error_scores(est, ref, mask, quiet) for est in out.values()]
        for name, (rms, peak, noise) in zip(out, scores, strict=True):
            result.metrics[name] = {"rmse": rms.tolist(), "peak_error": peak.tolist(), "noise_std": noise.tolist()}
    return result


def run_into(stream: object, terms: ObserverTerms, dest: np.ndarray) -> None:
    """``stream.run(terms)`` written into ``dest`` (rows of the estimate [m, n]): by the compiled core in
    place, by a reference stream through a copy."""
    from . import core  # (the module only: its library is loaded by the stream)

    if isinstance(stream, core.Stream) and dest.flags.c_contiguous:
        stream.run(terms, out=dest)
    else:
        dest[:] = stream.run(terms)  # type: ignore[attr-defined]


#: Chunks of robot terms computed ahead of the slowest observer (bounds the memory of terms in flight).
LOOKAHEAD = 2


def _run_in_threads(samples: JointSamples, robot: RobotModel, observers: Sequence[Observer], streams: Sequence,
                    families: set[Family], out: dict[str, np.ndarray], spans: Sequence[tuple[int, int]],
                    resets: set[int], progress: Callable[[int], None] | None) -> None:
    """The compiled core's observers over every chunk, each in a thread of its own that takes the chunks in
    order (the core releases the GIL: the observers run side by side, and the robot terms of the next
    chunks are computed here meanwhile, at most :data:`LOOKAHEAD` chunks ahead of the slowest); each
    observer's estimate written into ``out`` by its thread. The same calls on the same terms in the same
    order per observer as one after the other: the same numbers. ``progress`` hears a chunk once every
    observer is done with it; the first error (in chunk, then observer order) is raised, nothing more run."""
    from collections import deque

    def run(stream, terms, dest: np.ndarray, reset: bool) -> None:  # noqa: ANN001 - a core.Stream
        if reset:  # the source saw a restart or a gap here: start afresh, as the listener does
            stream.reset()
        run_into(stream, terms, dest)

    pools = [ThreadPoolExecutor(1, thread_name_prefix=f"fto-{obs.name}") for obs in observers]
    window: deque[tuple[int, list]] = deque()

    def finish_one() -> None:
        n, futures = window.popleft()
        for fut in futures:
            fut.result()
        if progress is not None:
            progress(n)

    try:
        for start, stop in spans:
            block = samples.take(slice(start, stop))
            try:
                terms = compute_terms(robot, block, families)
            except BaseException:
                while window:  # an earlier chunk's error first, as one chunk after the other would raise it
                    finish_one()
                raise
            window.append((len(block), [pool.submit(run, stream, terms, out[obs.name][start:stop], start in resets)
                                        for obs, stream, pool in zip(observers, streams, pools, strict=True)]))
            while len(window) > LOOKAHEAD:
                finish_one()
        while window:
            finish_one()
    finally:
        for pool in pools:
            pool.shutdown(cancel_futures=True)


class StreamingEstimator:
    """Sample-by-sample twin of :func:`estimate`: feed (t, q, q̇, τ) of one sample, get τ̂_ext per observer.

    On the compiled core with a robot the C core evaluates (the planar arm, a URDF robot on the C terms),
    a sample costs one C call (:class:`~fto_fmi.sample_step.SampleStep`: terms and every observer; through
    the CPython-API step where it is built, else ctypes; ``fast_step=False`` keeps to ctypes);
    otherwise (or with ``one_call=False``) the terms come from :func:`terms_from_arrays` and each observer
    steps on its own (same numbers)."""

    def __init__(self, robot: RobotModel, observers: Iterable[Observer], *, backend: Backend = "core",
                 max_step: float | None = None, one_call: bool = True, fast_step: bool = True) -> None:
        self.robot = robot
        self.observers = list(observers)
        self.families = {obs.family for obs in self.observers}
        self.streams = [make_stream(obs, check_max_step(max_step), backend) for obs in self.observers]
        self._names = [obs.name for obs in self.observers]
        self._n = int(robot.n)
        self._one: SampleStep | None = None
        if one_call and backend == "core" and len(self.streams) <= MAX_OBSERVERS:
            target = c_terms_of(robot)
            if target is not None:
                self._one = SampleStep(target, self.streams, self._n, use_fast=fast_step)
        #: with one observer on the one C step: the view of its estimate row (copied out per sample)
        self._first_row = None if self._one is None or len(self._names) != 1 else self._one.out[0]
        self._first_name = self._names[0] if self._names else ""
        #: the CPython-API step of the one C call (None: not built, or not on the one-call path)
        self._fast = None if self._one is None else self._one.fast

    def reset(self) -> None:
        """Re-initialise every observer at the next sample (after a gap or a time jump)."""
        for stream in self.streams:
            stream.reset()

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             state: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """τ̂_ext (N·m) of each observer at time t (s) for joint state q (rad), q̇ (rad/s), τ (N·m).
        ``state``: the same three as the rows of one [3, n] array, when the caller has it (one copy)."""
        fast = self._fast
        if fast is not None:  # the CPython-API step: q, q̇, τ read in place
            try:
                rc = fast(t, q, qd, tau)
            except (TypeError, ValueError):
                pass  # not three float64 rows of n (a list, another dtype, a view): copy them below
            else:
                if rc != 0:
                    self._one._fail(float(t), (q, qd, tau))  # type: ignore[union-attr]
                first = self._first_row
                if first is not None:
                    return {self._first_name: first.copy()}
                return self._estimates()
        one = self._one
        if one is not None:
            x = one.x
            if state is not None and state.shape == x.shape:
                try:
                    np.copyto(x, state)
                except (ValueError, TypeError):
                    self._bad(t, q, qd, tau)
                one.step(t)
                return self._estimates()
            n = self._n
            if len(q) == n and len(qd) == n and len(tau) == n:  # (no broadcasting of a shorter row)
                try:
                    x[0] = q
                    x[1] = qd
                    x[2] = tau
                except (ValueError, TypeError):
                    self._bad(t, q, qd, tau)
                one.step(t)
                return self._estimates()
        n = self._n
        try:
            x = np.stack([np.asarray(q, dtype=float), np.asarray(qd, dtype=float), np.asarray(tau, dtype=float)])
        except (ValueError, TypeError):
            self._bad(t, q, qd, tau)
        if x.shape != (3, n) or not np.isfinite(x).all() or not np.isfinite(t):
            self._bad(t, q, qd, tau)
        row = terms_from_arrays(self.robot, np.array([float(t)]), x[0:1], x[1:2], x[2:3], self.families).row(0)
        return {obs.name: stream.step(row) for obs, stream in zip(self.observers, self.streams, strict=True)}

    def _estimates(self) -> dict[str, np.ndarray]:
        """The one C step's estimates, copied out of its fixed buffer (name → [n] N·m)."""
        assert self._one is not None
        if self._first_row is not None:
            return {self._names[0]: self._first_row.copy()}
        block = self._one.out.copy()
        return {name: block[i] for i, name in enumerate(self._names)}

    def _bad(self, t: float, q: object, qd: object, tau: object) -> None:
        try:
            shown = np.stack([np.asarray(a, dtype=float) for a in (q, qd, tau)]).tolist()
        except (ValueError, TypeError):
            shown = [np.asarray(a).tolist() for a in (q, qd, tau)]  # type: ignore[misc]
        raise SampleError(
            f"sample at t={t} s: need finite q, qd, tau of {self.robot.n} joints each, got {shown}"
        )

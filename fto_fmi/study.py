"""The paper's 2-link study over noise seeds: Table 1 (RMSE per joint, per-step cost, residual noise).

``run_study(scenario, seeds, observers)`` simulates each seed, runs every observer through
:func:`fto_fmi.pipeline.estimate` and aggregates. Per-step times are measured here, side by side in one
process: the NumPy reference (one Python step per sample) and the compiled core (batch call).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import cast

import numpy as np

from .errors import ParameterError
from .observers import Observer, compute_terms, make_observer, run_reference
from .pipeline import Backend, estimate
from .sim.arm import SimRun
from .sim.scenarios import PAPER_TABLE1, PAPER_TE_US, Scenario


def scenario_observers(scenario: Scenario, names: Sequence[str], n: int,
                       overrides: Mapping[str, Mapping[str, object]] | None = None) -> list[Observer]:
    """Observers by name with the scenario's parameters (defaults for observers it does not list), each
    parameter of ``overrides`` (observer → parameters, e.g. tuned gains or a scheme) over them."""
    out = []
    for name in names:
        obs = make_observer(name, n)
        params = {**scenario.observers.get(obs.name, {}), **(overrides or {}).get(obs.name, {})}
        out.append(make_observer(obs.name, n, **params) if params else obs)
    return out


@dataclass
class StudyRow:
    """One observer's line of Table 1 (N·m, µs)."""

    observer: str
    rmse_per_seed: np.ndarray           #: [seeds, n]
    noise_std_per_seed: np.ndarray      #: [seeds, n]
    us_per_step: float                  #: NumPy reference, µs per sample
    us_per_step_core: float | None      #: compiled core, µs per sample
    params: dict[str, object] = field(default_factory=dict)

    @property
    def rmse(self) -> np.ndarray:
        return self.rmse_per_seed.mean(axis=0)

    @property
    def rmse_sd(self) -> np.ndarray:
        return self.rmse_per_seed.std(axis=0, ddof=1) if len(self.rmse_per_seed) > 1 else np.zeros(
            self.rmse_per_seed.shape[1])

    def to_dict(self) -> dict[str, object]:
        paper = PAPER_TABLE1.get(self.observer)
        return {
            "observer": self.observer,
            "rmse": self.rmse.tolist(),
            "rmse_sd": self.rmse_sd.tolist(),
            "rmse_per_seed": self.rmse_per_seed.tolist(),
            "us_per_step": self.us_per_step,
            "us_per_step_core": self.us_per_step_core,
            "paper_us_per_step": PAPER_TE_US.get(self.observer),
            "noise_std": self.noise_std_per_seed.mean(axis=0).tolist(),
            "paper_rmse": list(paper) if paper else None,
            "params": self.params,
        }


@dataclass
class Study:
    """The result of :func:`run_study`."""

    scenario: Scenario
    seeds: list[int]
    rows: list[StudyRow]
    first_run: SimRun
    first_estimates: dict[str, np.ndarray]

    def best_counts(self, target: str = "FTO") -> tuple[int, int]:
        """Seeds in which ``target`` has the lowest RMSE on every joint, and the number of seeds."""
        stack = np.stack([r.rmse_per_seed for r in self.rows])  # [obs, seeds, n]
        names = [r.observer for r in self.rows]
        if target not in names:
            return 0, len(self.seeds)
        best = np.argmin(stack, axis=0)  # [seeds, n]
        wins = np.all(best == names.index(target), axis=1)
        return int(wins.sum()), len(self.seeds)

    def to_dict(self) -> dict[str, object]:
        wins, total = self.best_counts()
        return {"scenario": self.scenario.to_dict(), "seeds": len(self.seeds), "seed_list": self.seeds,
                "fto_best_both_joints": {"seeds_won": wins, "seeds": total},
                "rows": [r.to_dict() for r in self.rows]}


#: Samples the NumPy reference observers are timed on (T_e of the reference column).
REF_TIMING_SAMPLES = 1000


def time_per_step(fn: Callable[[], object], n_samples: int, repeat: int = 3) -> float:
    """Best-of-``repeat`` wall time of ``fn`` divided by ``n_samples``, in µs per sample."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / n_samples * 1e6


def run_study(scenario: Scenario, seeds: Sequence[int], names: Sequence[str], *, backend: Backend = "core",
              time_core: bool = True, progress: Callable[[int], None] | None = None,
              params: Mapping[str, Mapping[str, object]] | None = None,
              on_stage: Callable[[str, int], None] | None = None,
              on_first: Callable[[SimRun, dict[str, np.ndarray]], None] | None = None) -> Study:
    """Simulate ``seeds`` and score the observers ``names`` (``params`` over the scenario's); times measured
    on the first seed. ``progress(1)`` after each seed, then (after ``on_stage("timing", observers)``)
    after each observer timed. ``on_first(run, estimates)`` as soon as the first seed is scored (its run and
    τ̂_ext per observer, N·m: e.g. to start drawing its figures while the other seeds simulate)."""
    robot = scenario.robot()
    observers = scenario_observers(scenario, names, robot.n, params)
    rmse: dict[str, list[np.ndarray]] = {o.name: [] for o in observers}
    noise: dict[str, list[np.ndarray]] = {o.name: [] for o in observers}
    first_run: SimRun | None = None
    first_est: dict[str, np.ndarray] = {}
    for seed in seeds:
        run = scenario.run(seed)
        est = estimate(run.samples, robot, observers, backend=backend, max_step=scenario.max_step,
                       score_window=scenario.score_window)
        for obs in observers:
            rmse[obs.name].append(np.asarray(est.metrics[obs.name]["rmse"]))
            noise[obs.name].append(np.asarray(est.metrics[obs.name]["noise_std"]))
        if first_run is None:
            first_run, first_est = run, est.tau_ext
            if on_first is not None:
                on_first(run, first_est)
        if progress is not None:
            progress(1)
    if first_run is None:
        raise ParameterError("run_study needs at least one seed")
    rows = []
    if on_stage is not None:
        on_stage("timing", len(observers))
    for obs in observers:
        terms = compute_terms(robot, first_run.samples, {obs.family})
        n_samples = len(terms)
        # the NumPy reference's per-step cost is the same on every sample: timed on the first REF_TIMING_SAMPLES
        # (its Python loop is the slowest part of a study, ~0.7 s per observer over a 4001-sample run)
        ref_terms = terms.slice(slice(0, min(n_samples, REF_TIMING_SAMPLES)))
        us_ref = time_per_step(partial(run_reference, obs, ref_terms, scenario.max_step), len(ref_terms),
                               repeat=2)
        us_core = None
        if time_core:
            from . import core  # compiled core, imported on use

            us_core = core.per_step_us(obs, terms, scenario.max_step, repeat=20)
        rows.append(StudyRow(obs.name, np.array(rmse[obs.name]), np.array(noise[obs.name]), us_ref, us_core,
                             obs.describe()))
        if progress is not None:
            progress(1)
    return Study(scenario, list(seeds), rows, first_run, first_est)


def format_table(study: Study) -> str:
    """Table 1 as Markdown, next to the paper's numbers, with the chosen scenario values below it."""
    head = ("| observer | RMSE 1 (N·m) | paper | Δ | RMSE 2 (N·m) | paper | Δ | noise std 1, 2 (N·m) "
            "| µs/step NumPy | µs/step core | paper T_e (µs) |")
    lines = [head, "|" + "---|" * 11]
    for row in study.rows:
        paper = PAPER_TABLE1.get(row.observer)
        cells = [row.observer]
        for j in range(2):
            cells.append(f"{row.rmse[j]:.4f} ± {row.rmse_sd[j]:.4f}")
            if paper:
                cells += [f"{paper[j]:.4f}", f"{(row.rmse[j] / paper[j] - 1) * 100:+.1f} %"]
            else:
                cells += ["–", "–"]
        ns = row.noise_std_per_seed.mean(axis=0)
        cells.append(f"{ns[0]:.4f}, {ns[1]:.4f}")
        cells.append(f"{row.us_per_step:.2f}")
        cells.append("–" if row.us_per_step_core is None else f"{row.us_per_step_core:.3f}")
        te = PAPER_TE_US.get(row.observer)
        cells.append("–" if te is None else f"{te:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    wins, total = study.best_counts()
    lines.append("")
    lines.append(f"FTO has the lowest RMSE on both joints in {wins} of {total} seed(s).")
    lines.append("")
    lines.append("Scenario values the paper does not state:")
    choices = cast(dict[str, str], study.scenario.to_dict()["choices"])
    for key, text in choices.items():
        lines.append(f"- {key}: {text}")
    return "\n".join(lines) + "\n"

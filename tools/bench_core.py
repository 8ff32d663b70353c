"""Benchmark: the compiled C core's batch run vs the per-sample NumPy reference loop, 2-DOF, in one process.

The signals are the paper scenario's (seed 0) tiled to ``--samples`` samples with a continuing time base.
The core runs every observer over all of them (best of ``--repeat``); the reference loop
(``run_reference``, one Python step per sample) is timed on the first ``--ref-samples`` samples and its
per-sample time scaled, since 10^6 reference steps take minutes. Prints per-step µs, the speed-up per
observer and the FTO/GMO cost ratio (paper: 9.64 / 5.79 = 1.66); the last line is one JSON object.

    .venv/bin/python tools/bench_core.py --samples 1000000 --ref-samples 20000
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fto_fmi import core
from fto_fmi.observers import (
    SCHEMES,
    Observer,
    ObserverTerms,
    ReferenceStream,
    compute_terms,
    make_observer,
    observer_class,
    run_reference,
)
from fto_fmi.sim import paper_scenario

OBSERVERS = ("FTO", "ESO", "GMO", "NDOB", "STA", "FTO_reduced", "FTO_basic")


def tiled_terms(samples: int) -> ObserverTerms:
    """The paper scenario's terms repeated to ``samples`` rows, time continuing at 1 ms."""
    sc = paper_scenario()
    base = compute_terms(sc.robot(), sc.run(seed=0).samples)
    reps = -(-samples // len(base))
    fields = {}
    for name in ("p", "tau_p", "q", "qd", "tau_a", "M", "Minv"):
        arr = getattr(base, name)
        fields[name] = np.ascontiguousarray(np.concatenate([arr] * reps)[:samples])
    t = np.arange(samples) * sc.dt
    return ObserverTerms(t, **fields)


def observer(name: str, scheme: str) -> Observer:
    """The observer with paper gains, in ``scheme`` when it takes it (else its only one, euler)."""
    return make_observer(name, 2, **({"scheme": scheme} if scheme in observer_class(name).schemes else {}))


def best_time(fn, repeat: int) -> float:  # noqa: ANN001
    """Smallest wall time of ``repeat`` calls of fn(), s."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1_000_000, help="samples for the core (default 10^6)")
    parser.add_argument("--ref-samples", type=int, default=20_000,
                        help="samples for the NumPy reference loop, scaled to --samples (default 20000)")
    parser.add_argument("--repeat", type=int, default=3, help="core runs per observer; the best counts")
    parser.add_argument("--max-step", type=float, default=None, help="observer sub-step, s (default none)")
    parser.add_argument("--scheme", choices=SCHEMES, default="euler",
                        help="the step of the observers that take both (default euler; GMO, NDOB: euler)")
    args = parser.parse_args(argv)
    if args.samples < 1 or args.ref_samples < 1 or args.repeat < 1:
        parser.error("--samples, --ref-samples and --repeat must be >= 1")

    terms = tiled_terms(args.samples)
    ref_terms = terms.slice(slice(0, min(args.ref_samples, args.samples)))
    results: dict[str, dict[str, float]] = {}
    print(f"2-DOF, {args.samples} samples for the core, {len(ref_terms)} for the reference (scaled)")
    print(f"{'observer':<12} {'core µs/step':>13} {'ref µs/step':>12} {'speed-up':>10}")
    for name in OBSERVERS:
        obs = observer(name, args.scheme)
        core_us = core.per_step_us(obs, terms, args.max_step, args.repeat)
        cpu0 = time.process_time()
        ref_s = best_time(lambda obs=obs: run_reference(obs, ref_terms, args.max_step), 1)
        ref_cpu_us = (time.process_time() - cpu0) / len(ref_terms) * 1e6  # CPU: on a loaded machine
        ref_us = ref_s / len(ref_terms) * 1e6
        core_s = core_us * args.samples * 1e-6
        results[name] = {"core_us_per_step": core_us, "ref_us_per_step": ref_us,
                         "ref_cpu_us_per_step": ref_cpu_us,
                         "ref_scaled_s": ref_us * args.samples * 1e-6, "core_s": core_s,
                         "speedup": ref_us / core_us}
        print(f"{name:<12} {core_us:13.4f} {ref_us:12.2f} {ref_us / core_us:9.0f}x")
    rows = [ref_terms.row(k) for k in range(min(len(ref_terms), 5000))]
    stream_us = {}
    for label, stream in (("core", core.Stream(observer("FTO", args.scheme))),
                          ("reference", ReferenceStream(observer("FTO", args.scheme)))):
        t0 = time.perf_counter()
        for row in rows:
            stream.step(row)
        stream_us[label] = (time.perf_counter() - t0) / len(rows) * 1e6
    print(f"FTO streaming, one step() call per sample: core {stream_us['core']:.2f} µs, "
          f"reference {stream_us['reference']:.2f} µs (Python call overhead dominates)")
    ratio = results["FTO"]["core_us_per_step"] / results["GMO"]["core_us_per_step"]
    print(f"FTO/GMO cost ratio (core): {ratio:.2f}  (paper 9.64/5.79 = 1.66)")
    print(f"FTO speed-up over the reference loop: {results['FTO']['speedup']:.0f}x (goal >= 50x)")
    summary = {
        "benchmark": "core_batch_vs_reference_loop", "n_joints": 2, "samples": args.samples,
        "ref_samples": len(ref_terms), "ref_scaled": len(ref_terms) < args.samples,
        "max_step": args.max_step, "scheme": args.scheme, "fto_gmo_cost_ratio": ratio,
        "fto_speedup": results["FTO"]["speedup"], "fto_stream_step_us": stream_us, "observers": results,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

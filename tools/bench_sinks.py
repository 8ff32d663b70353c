"""Benchmark: the outputs of one analysed log (issue 15's sinks), each fast path against the way it was done before.

One process, one analysis of the log (``tools/make_sample_logs.py --samples N``, FTO + ESO + GMO), then,
alternating old and new ``--repeat`` times (the machine is shared: CPU seconds compare runs, wall times are
printed with the load average beside them):

1. ``png``: the pixels of the log's three figures (overview and one per joint, as the analysis draws them)
   encoded by Pillow at zlib level 1 (RGB, as before) and by :func:`fto_fmi.plots_png.png_bytes`; CPU
   seconds and bytes of the three, and a check that Pillow decodes both to the same pixels.
2. ``parquet``: ``estimates.parquet`` alone at zstd level 1 (before) and at
   :data:`~fto_fmi.analysis.sinks.tables.PARQUET_ZSTD_LEVEL`; CPU seconds and bytes.
3. ``overlay``: ``overlay.mcap`` flushed to the disk before its rename (before) and not (it is written
   into the log's staging folder, published whole by a rename); wall and CPU seconds.
4. ``sinks``: every output of the log side by side as the CLI writes them (figures in a forked child),
   wall and CPU seconds (this process and its children) — the new code only, for the record.

The last line of output is one JSON object.

    .venv/bin/python tools/bench_sinks.py [--samples 1000000] [--repeat 3] [--log FILE]
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_logs import given_or_made_log, print_load_and_json, ratio

ROOT = Path(__file__).resolve().parents[1]
OBSERVERS = ("FTO", "ESO", "GMO")


def _cpu() -> float:
    """CPU seconds (user + sys) of this process and the children it has waited for."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _thread_cpu() -> float:
    """CPU seconds of the calling thread."""
    r = resource.getrusage(resource.RUSAGE_THREAD)
    return r.ru_utime + r.ru_stime


def _alternate(repeat: int, sides: dict[str, Callable[[], object]],
               clock: Callable[[], float]) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Run each side once per round, ``repeat`` rounds; (clock seconds, wall seconds) of every run by side."""
    spent: dict[str, list[float]] = {k: [] for k in sides}
    wall: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(repeat):
        for name, run in sides.items():
            c, t = clock(), time.perf_counter()
            run()
            spent[name].append(clock() - c)
            wall[name].append(time.perf_counter() - t)
    return spent, wall


def _pillow_png(pixels: np.ndarray) -> bytes:
    """The encoding before: Pillow's PNG writer at zlib level 1."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(pixels, "RGB").save(buf, format="png", compress_level=1, dpi=(110, 110))
    return buf.getvalue()


def _decoded(data: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


def main(argv: list[str] | None = None) -> int:
    """Make the log, time the old and new ways side by side, print the ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=3, help="rounds of old and new (best of each is reported)")
    ap.add_argument("--log", type=Path, help="use this MCAP instead of generating one")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.samples < 10:
        ap.error("--repeat must be >= 1 and --samples >= 10")
    from fto_fmi import analysis as an
    from fto_fmi.analysis.sinks import LogJob, sink_module, write_all
    from fto_fmi.analysis.sinks import tables as tables_sink
    from fto_fmi.logs import mcap_io
    from fto_fmi.plots import PNG_COMPRESS_LEVEL
    from fto_fmi.plots_png import png_bytes

    work = Path(tempfile.mkdtemp(prefix="bench_sinks."))
    try:
        log = given_or_made_log(args.log, args.samples, work)
        opts = an.AnalyzeOptions(observers=OBSERVERS)
        analysis = an.run_analysis(an.read_samples(log, opts), opts, name="long")
        job = LogJob(log, log.name, opts)
        load_before = os.getloadavg()
        result: dict[str, Any] = {"bench": "sinks", "samples": len(analysis.samples), "repeat": args.repeat}

        figures = work / "figures"
        figures.mkdir()
        names = [f for m in ("overview", "plots") for f in sink_module(m).write(analysis, figures, job)]
        pixels = [_decoded((figures / f).read_bytes()) for f in names]
        out: dict[str, list[bytes]] = {}

        def encode(name: str, func: Callable[[np.ndarray], bytes]) -> Callable[[], None]:
            return lambda: out.__setitem__(name, [func(p) for p in pixels])
        cpu, _ = _alternate(args.repeat, {
            "old": encode("old", _pillow_png),
            "new": encode("new", lambda p: png_bytes(p, 110, {"Software": "bench"}, PNG_COMPRESS_LEVEL))},
            _thread_cpu)
        same = all(np.array_equal(_decoded(a), _decoded(b)) and np.array_equal(_decoded(b), p)
                   for a, b, p in zip(out["old"], out["new"], pixels, strict=True))
        png = {"figures": names, "cpu_old_s": round(min(cpu["old"]), 4), "cpu_new_s": round(min(cpu["new"]), 4),
               "ratio": ratio(min(cpu["old"]), min(cpu["new"])), "same_pixels": same,
               "bytes_old": sum(map(len, out["old"])), "bytes_new": sum(map(len, out["new"]))}
        result["png"] = png
        print(f"PNG of {len(names)} figures: Pillow {png['cpu_old_s']:.3f} CPU-s, ours {png['cpu_new_s']:.3f} "
              f"({png['ratio']}x less); {png['bytes_old'] / 1e6:.2f} -> {png['bytes_new'] / 1e6:.2f} MB; "
              f"same pixels: {same}")

        cols = tables_sink.estimates_table(analysis)
        level_new = tables_sink.PARQUET_ZSTD_LEVEL
        size: dict[str, int] = {}

        def parquet(name: str, level: int) -> Callable[[], None]:
            def run() -> None:
                folder = work / f"parquet-{name}"
                folder.mkdir(exist_ok=True)
                tables_sink.PARQUET_ZSTD_LEVEL = level
                try:
                    tables_sink.write_tables(cols, folder, parquet=True, csv=False)
                finally:
                    tables_sink.PARQUET_ZSTD_LEVEL = level_new
                size[name] = (folder / tables_sink.PARQUET_FILE).stat().st_size
            return run
        cpu, _ = _alternate(args.repeat, {"old": parquet("old", 1), "new": parquet("new", level_new)}, _cpu)
        pq = {"level_old": 1, "level_new": level_new, "cpu_old_s": round(min(cpu["old"]), 4),
              "cpu_new_s": round(min(cpu["new"]), 4), "ratio": ratio(min(cpu["old"]), min(cpu["new"])),
              "bytes_old": size["old"], "bytes_new": size["new"]}
        result["parquet"] = pq
        print(f"estimates.parquet: zstd 1 {pq['cpu_old_s']:.3f} CPU-s {pq['bytes_old'] / 1e6:.1f} MB, zstd "
              f"{level_new} {pq['cpu_new_s']:.3f} CPU-s {pq['bytes_new'] / 1e6:.1f} MB ({pq['ratio']}x)")

        real_init = mcap_io.McapWriter.__init__

        def overlay(durable: bool) -> Callable[[], None]:
            def run() -> None:
                def init(self: Any, *a: Any, **kw: Any) -> None:
                    real_init(self, *a, **(kw | {"durable": durable}))
                mcap_io.McapWriter.__init__ = init  # type: ignore[method-assign]
                try:
                    sink_module("overlay").write(analysis, work, job)
                finally:
                    mcap_io.McapWriter.__init__ = real_init  # type: ignore[method-assign]
            return run
        cpu, wall = _alternate(args.repeat, {"old": overlay(True), "new": overlay(False)}, _cpu)
        ov = {"wall_old_s": round(min(wall["old"]), 3), "wall_new_s": round(min(wall["new"]), 3),
              "cpu_old_s": round(min(cpu["old"]), 3), "cpu_new_s": round(min(cpu["new"]), 3),
              "wall_ratio": round(min(wall["old"]) / min(wall["new"]), 3)}
        result["overlay"] = ov
        print(f"overlay.mcap: with fsync {ov['wall_old_s']:.2f} s wall ({ov['cpu_old_s']:.2f} CPU-s), without "
              f"{ov['wall_new_s']:.2f} s ({ov['cpu_new_s']:.2f} CPU-s): {ov['wall_ratio']:.2f}x")

        runs = []
        for k in range(args.repeat):
            folder = work / f"all{k}"
            folder.mkdir()
            c, t = _cpu(), time.perf_counter()
            write_all(analysis, folder, job, threads=True)
            runs.append((time.perf_counter() - t, _cpu() - c))
        result["sinks"] = {"wall_s": round(min(r[0] for r in runs), 3), "cpu_s": round(min(r[1] for r in runs), 3),
                           "wall_runs_s": [round(r[0], 3) for r in runs]}
        print(f"every output side by side (as the CLI): best {result['sinks']['wall_s']:.2f} s wall, "
              f"{result['sinks']['cpu_s']:.2f} CPU-s (this process and the forked figures)")
        print_load_and_json(result, load_before)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

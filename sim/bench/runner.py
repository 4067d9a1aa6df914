"""`fabsim bench`: error against run time, for every pipeline.

The user's demand (SPEC.md): every simulation reports its error beside its run
time. Each pipeline has a bench module with the same two functions:

    run(quick, scene_dir, threads, progress) -> list[point]
    markdown(points) -> str            (optional: its own tables; else a generic one)

and a point is a dict with `pipeline`, `case`, `case_title`, `label`,
`parameters`, `runtime_s`, `error` (None where there is none), `error_kind`,
`reference` and `details` (per-stage `timings_s`, mesh size, ...).

`run_bench` runs the chosen pipelines and writes, atomically into one folder:

- `bench.json`  the list of points of all pipelines;
- `bench.md`    one section per pipeline, one table per case, run time beside
  each error;
- `<pipeline>_<case>.png`  error against run time, log-log, for every case
  with at least one positive error.
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from fabsim import __version__, _core
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import plain
from fabsim.sim.bench import big_scans, droplets, hydrographics, multi_immersion, thermoforming
from fabsim.sim.bench.tables import Progress, generic_markdown, plot_case

# pipeline -> (bench module, section title), in the order of the issues
PIPELINES: dict[str, tuple[Any, str]] = {
    "thermoform": (thermoforming, "Thermoforming"),
    "droplets": (droplets, "Water drops"),
    "hydrographics": (hydrographics, "Hydrographic printing"),
    "multi_immersion": (multi_immersion, "Multi-immersion hydrographics"),
    "big_scans": (big_scans, "Big scans: load time and peak memory"),
}


# --------------------------------------------------------------------------- driver

def bench_module(pipeline: str):
    if pipeline not in PIPELINES:
        raise ValueError(f"unknown bench pipeline {pipeline!r} (known: {', '.join(PIPELINES)})")
    return PIPELINES[pipeline][0]


def run_bench(out_dir, quick: bool = False, progress: Progress | None = None, threads: int | None = None,
              pipelines: list[str] | tuple[str, ...] | None = None,
              configs: dict[str, Any] | None = None) -> list[dict]:
    """Run the pipelines' sweeps and write bench.json, bench.md and the plots into out_dir (atomically).

    configs: pipeline -> configuration passed to that module's `run` (tests use tiny ones)."""
    progress = progress or (lambda f, m: None)
    chosen = list(pipelines) if pipelines else list(PIPELINES)
    modules = {p: bench_module(p) for p in chosen}
    configs = configs or {}
    t0 = time.perf_counter()
    points: list[dict] = []
    sections: list[tuple[str, list[dict], Any]] = []
    with tempfile.TemporaryDirectory(prefix="fabsim-bench-") as scene:
        for i, (name, mod) in enumerate(modules.items()):
            sub = Path(scene) / name
            sub.mkdir()
            n = len(modules)

            def prog(f, m, i=i, name=name):
                progress(min(0.999, (i + min(max(f, 0.0), 1.0)) / n), f"{name}: {m}")

            kw = {"config": configs[name]} if name in configs else {}
            pts = mod.run(quick, sub, threads, prog, **kw)
            points += pts
            sections.append((name, pts, mod))
    wall = time.perf_counter() - t0
    threads_used = next((p["details"].get("threads") for p in points if p.get("details", {}).get("threads")),
                        threads)
    if threads_used is None:  # no --threads and no pipeline said: what the native loops used
        threads_used = _core.get_num_threads()
    mode = "custom" if configs else ("quick" if quick else "full")
    md = ["# fabsim bench: error against run time", "",
          f"Mode: {mode}; {threads_used} native thread{'' if threads_used == 1 else 's'}; "
          f"bench wall time {wall:.0f} s; fabsim {__version__}; pipelines: {', '.join(chosen)}.", ""]
    for name, pts, mod in sections:
        md += [f"## {PIPELINES[name][1]}", ""]
        md.append(mod.markdown(pts) if hasattr(mod, "markdown") else generic_markdown(pts))
    with atomic_output_dir(out_dir) as tmp:
        (tmp / "bench.json").write_text(json.dumps(plain(points), indent=2, allow_nan=False))
        (tmp / "bench.md").write_text("\n".join(md))
        for name, pts, _ in sections:
            for case in dict.fromkeys(p["case"] for p in pts):
                plot_case([p for p in pts if p["case"] == case], tmp / f"{name}_{case}.png")
    progress(1.0, f"bench done in {wall:.0f} s")
    return points

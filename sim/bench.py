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

import importlib
import json
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from .outputs import atomic_output_dir
from .report import _plain as plain

Progress = Callable[[float, str], None]

# pipeline -> (bench module, section title), in the order of the issues
PIPELINES: dict[str, tuple[str, str]] = {
    "thermoform": ("bench_thermoform", "Thermoforming"),
    "droplets": ("bench_droplets", "Water drops"),
    "hydrographics": ("bench_hydrographics", "Hydrographic printing"),
    "multi_immersion": ("bench_multi_immersion", "Multi-immersion hydrographics"),
}
# Stages that are bookkeeping, not work, in the "what dominates" lines.
_NOT_STAGES = ("total",)


# --------------------------------------------------------------------------- shared formatting

def fmt_value(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if v == 0:
            return "0"
        if abs(v) >= 1000 or abs(v) < 1e-3:
            return f"{v:.{digits}g}"
        return f"{v:.{digits}g}" if abs(v) < 1 else f"{v:.{max(1, digits - 1)}f}"
    return str(v)


def fmt_secs(s: float) -> str:
    return f"{s:.2f}" if s < 10 else f"{s:.1f}"


def stage_split(timings: dict) -> dict:
    """Per-stage seconds of a report's `timings_s`, without the total."""
    return {k: float(v) for k, v in timings.items() if k not in _NOT_STAGES and v is not None}


def dominant_stage(timings: dict) -> tuple[str, float, float]:
    """(stage, seconds, share of total) of the largest stage."""
    split = stage_split(timings)
    if not split:
        return "n/a", 0.0, 0.0
    k = max(split, key=split.get)
    total = float(timings.get("total") or sum(split.values()))
    return k, split[k], split[k] / total if total > 0 else 0.0


def run_parts(parts: list, progress: Progress, done: str) -> list[dict]:
    """Run a pipeline's bench parts [(name, fn(progress) -> points)] in order, each
    with its share of the progress bar; returns all their points."""
    pts: list[dict] = []
    for i, (name, fn) in enumerate(parts):
        progress(i / len(parts), name)
        pts += fn(lambda f, m, i=i: progress((i + min(max(f, 0.0), 1.0)) / len(parts), m))
    progress(1.0, done)
    return pts


def generic_markdown(points: list[dict]) -> str:
    """One table per case for a pipeline without its own renderer."""
    lines = []
    for name in dict.fromkeys(p["case"] for p in points):
        pts = [p for p in points if p["case"] == name]
        lines += [f"### {pts[0].get('case_title', name)}", "", f"Error: {pts[0]['error_kind']}.", "",
                  "| run | run time (s) | error | reference | dominant stage |", "|---|---|---|---|---|"]
        for p in pts:
            st, s, share = dominant_stage(p.get("details", {}).get("timings_s", {}))
            lines.append(f"| {p['label']} | {fmt_secs(p['runtime_s'])} | {fmt_value(p['error'])} | "
                         f"{p['reference']} | {st} {fmt_secs(s)} s ({100 * share:.0f} %) |")
        lines.append("")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- plots

def plot_case(points: list[dict], path: Path) -> bool:
    """Log-log error against run time of one case; False (no file) when no positive error exists."""
    pts = [p for p in points if p["error"] is not None and p["error"] > 0 and p["runtime_s"] > 0]
    if not pts:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=110)
    ax.loglog([p["runtime_s"] for p in pts], [p["error"] for p in pts], "o-", color="C0")
    for p in pts:
        ax.annotate(p["label"], (p["runtime_s"], p["error"]), textcoords="offset points", xytext=(5, 4),
                    fontsize=8)
    ax.set_xlabel("run time (s)")
    ax.set_ylabel(pts[0]["error_kind"])
    ax.set_title(pts[0].get("case_title", pts[0]["case"]), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


# --------------------------------------------------------------------------- driver

def bench_module(pipeline: str):
    if pipeline not in PIPELINES:
        raise ValueError(f"unknown bench pipeline {pipeline!r} (known: {', '.join(PIPELINES)})")
    return importlib.import_module(f".{PIPELINES[pipeline][0]}", __package__)


def available_pipelines() -> list[str]:
    """Pipelines whose bench module exists in this installation."""
    import importlib.util

    return [k for k, (mod, _) in PIPELINES.items() if importlib.util.find_spec(f"{__package__}.{mod}") is not None]


def run_bench(out_dir, quick: bool = False, progress: Progress | None = None, threads: int | None = None,
              pipelines: list[str] | tuple[str, ...] | None = None,
              configs: dict[str, Any] | None = None) -> list[dict]:
    """Run the pipelines' sweeps and write bench.json, bench.md and the plots into out_dir (atomically).

    configs: pipeline -> configuration passed to that module's `run` (tests use tiny ones)."""
    from fabsim import __version__

    progress = progress or (lambda f, m: None)
    chosen = list(pipelines) if pipelines else available_pipelines()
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
        from fabsim import _core

        threads_used = _core.get_num_threads()
    mode = "custom" if configs else ("quick" if quick else "full")
    md = [f"# fabsim bench: error against run time", "",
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

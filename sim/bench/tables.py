"""The bench's shared tables and plots: number formatting, the stage that dominates a
run, a pipeline's parts run in order with one progress bar, the generic per-case table
and the error-against-run-time plot (the bench.json point schema: sim/bench/runner.py)."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)

from fabsim import _core  # noqa: E402

Progress = Callable[[float, str], None]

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


def bench_setup(quick: bool, threads: int | None, progress: Progress | None, config, quick_config, full_config):
    """What every pipeline's bench `run` starts with: a progress callback (a silent one when
    None), its configuration (the given one, else the quick or the full sweep) and the native
    thread count it runs with (capped by `threads`; reported beside every point)."""
    if threads:
        _core.set_num_threads(int(threads))
    return progress or (lambda f, m: None), config or (quick_config if quick else full_config), _core.get_num_threads()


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

"""Error against run time from a `fabsim bench` bench.json (sim/bench/runner.py's
points: pipeline, case, case_title, label, runtime_s, error, error_kind, ...),
log-log, one series per case (pyqtgraph). `load_bench_series` is plain Python;
`BenchPlotPanel` only draws what it returns."""
from __future__ import annotations

import json
from pathlib import Path
from fabsim.sim.errors import InputError

REQUIRED = ("pipeline", "case", "runtime_s", "error")


def load_bench_series(path) -> dict:
    """bench.json -> {"pipeline/case": {"title", "error_kind", "runtime_s": [...],
    "error": [...], "labels": [...]}} over the points with a positive error and
    run time (a log-log plot cannot show the others). InputError naming the
    file on anything that is not a bench.json."""
    p = Path(path)
    try:
        pts = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(p, "bench file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(p, f"not a readable JSON file ({' '.join(str(exc).split())[:100]})") from None
    if not isinstance(pts, list) or not pts:
        raise InputError(p, "not a bench.json: expected a non-empty list of points (fabsim bench --out DIR)")
    out: dict = {}
    for i, q in enumerate(pts):
        if not isinstance(q, dict) or any(k not in q for k in REQUIRED):
            raise InputError(p, f"point {i}: not a bench point (needs {', '.join(REQUIRED)})")
        err, rt = q["error"], q["runtime_s"]
        if not isinstance(err, (int, float)) or not isinstance(rt, (int, float)) or err <= 0 or rt <= 0:
            continue
        key = f"{q['pipeline']}/{q['case']}"
        s = out.setdefault(key, {"title": q.get("case_title", q["case"]), "error_kind": q.get("error_kind", "error"),
                                 "runtime_s": [], "error": [], "labels": []})
        s["runtime_s"].append(float(rt))
        s["error"].append(float(err))
        s["labels"].append(str(q.get("label", "")))
    if not out:
        raise InputError(p, "no point with a positive error and run time to plot")
    return out


def make_bench_panel(window):
    import pyqtgraph as pg
    from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

    class _Panel(QWidget):
        def __init__(self):
            super().__init__()
            lay = QVBoxLayout(self)
            self.plot = pg.PlotWidget()
            self.plot.setLogMode(x=True, y=True)
            self.plot.setLabel("bottom", "run time (s)")
            self.plot.setLabel("left", "error (each case's own measure)")
            self.plot.showGrid(x=True, y=True, alpha=0.3)
            self.legend = self.plot.addLegend(offset=(10, 10))
            lay.addWidget(self.plot, 1)
            self.info = QLabel("File ▸ Load bench.json… (from `fabsim bench --out DIR`)")
            self.info.setWordWrap(True)
            lay.addWidget(self.info)
            self.series: dict = {}
            self.curves: dict = {}

        def show_series(self, series: dict, source: str = "") -> None:
            self.plot.clear()
            self.legend.clear()
            self.series, self.curves = series, {}
            for k, (key, s) in enumerate(series.items()):
                colour = pg.intColor(k, hues=max(len(series), 3))
                self.curves[key] = self.plot.plot(s["runtime_s"], s["error"], pen=pg.mkPen(colour, width=2),
                                                  symbol="o", symbolSize=6, symbolBrush=colour,
                                                  name=f"{key}: {s['error_kind']}")
            n = sum(len(s["error"]) for s in series.values())
            self.info.setText(f"{source}: {len(series)} cases, {n} points (log-log; each case's error in its "
                              "own measure, see the legend)")

    return _Panel()

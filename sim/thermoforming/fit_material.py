"""Fitting the sheet material (thesis §4.6): σ0 and K (and Y when asked) by
brute-force grid search against a measurement.

Two kinds of measurement (CSV with a header line):
- free inflation, columns `pressure_pa,apex_height_mm`: the bubble test
  (`fabsim thermoform --no-mold --sheet-shape circle`). Each grid point runs the
  same free inflation up to the largest measured pressure; the simulated apex
  curve is interpolated linearly at the measured pressures. Error: RMS of the
  apex height differences, mm.
- printed grid nodes formed over a known mold, columns
  `u_mm,v_mm,x_mm,y_mm,z_mm`: (u, v) is the node on the flat sheet in the
  simulation's sheet frame (sheet centred at the origin, mm), (x, y, z) its
  measured position after forming in the simulation's mold frame (mold centred
  on the work area, resting on the bed z = 0, z up). Each grid point forms the
  sheet over the mold; a node is carried to the formed sheet by its barycentric
  coordinates in its flat triangle (as the print pattern is, §4.3.3). Error:
  RMS 3D distance between simulated and measured nodes, mm.

The search: a log-spaced grid over (σ0, K) (20×20 by default, thesis §4.6),
times a log-spaced Y axis with `fit_youngs`; then a finer grid spanning one
coarse step either side of the best point. Runs go to a local process pool
(one single-threaded simulation per core) or, with `scheduler`, to a Dask
distributed cluster. Every finished run is stored in the cache folder as one
JSON file keyed by a hash of everything that determines it, so an interrupted
fit resumes where it stopped and a repeated fit does no new runs.

`fit_material(inputs, progress, cancel)` is the pipeline function (CLI, GUI,
tests); it writes nothing but cache files. `write_fit_outputs` writes fit.json,
error_surface.png and report.json atomically; `run_fit_material` does both.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fabsim.sim.errors import Cancelled, FabsimError, InputError
from fabsim.sim.files import read_input_text, TABLE_FILE_LIMIT
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.report import Report, plain
from fabsim import __version__, _core
from fabsim.sim import model_io, resource_guard
from fabsim.sim.options import at_least, default_of, option, option_name, same_option
from fabsim.sim.thermoforming.inputs import FORMING_PRESSURE_PA, PRINTED_SHEET_MM, ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform

Progress = Callable[[float, str], None]

INFLATION_COLUMNS = ("pressure_pa", "apex_height_mm")
GRID_COLUMNS = ("u_mm", "v_mm", "x_mm", "y_mm", "z_mm")
# bump when the meaning of a cached run changes (observable, sampling, error)
CACHE_FORMAT = 1
# memory of one run of the search (resource_guard): its task and result dicts, and
# per measured point the formed position kept in the result
RUN_BYTES = 4000
RUN_BYTES_PER_POINT = 200
SEARCH = (f"search (log-spaced; thesis σ0 = {default_of(ThermoformInputs, 'yield_stress_pa'):g} Pa, "
          f"K = {default_of(ThermoformInputs, 'hardening_pa'):g} Pa, Y = {default_of(ThermoformInputs, 'youngs_modulus_mpa'):g} MPa)")
RUN = "simulation of each run (coarse sheet by default: each run must be cheap)"
EXECUTION = "execution"


@dataclass
class FitInputs:
    measurement_path: str = option(help="measurement CSV (header line naming the columns)")
    mold_path: str | None = option(None, help="the mold the grid-node sheet was formed over (OBJ, PLY, STL, OFF, GLB)",
                                   cli="--mold")
    # search space (log-spaced grids around the thesis' values)
    sigma0_range_pa: tuple[float, float] = option((22.0, 2200.0), unit="Pa", help="σ0 range LO,HI",
                                                  cli="--sigma0-range", group=SEARCH)
    hardening_range_pa: tuple[float, float] = option((100.0, 10000.0), unit="Pa", help="K range LO,HI",
                                                     cli="--hardening-range", group=SEARCH)
    youngs_range_mpa: tuple[float, float] = option((0.25, 4.0), unit="MPa", help="Y range LO,HI with --fit-youngs",
                                                   cli="--youngs-range", group=SEARCH)
    sigma0_steps: int = option(20, range=at_least(1), help="grid points over σ0 (--grid NS,NK)", group=SEARCH)
    hardening_steps: int = option(20, range=at_least(1), help="grid points over K (--grid NS,NK)", group=SEARCH)
    youngs_steps: int = option(5, range=at_least(1), help="grid points over Y with --fit-youngs",
                               cli="--youngs-steps", group=SEARCH)
    fit_youngs: bool = option(False, help="search Y too", cli="--fit-youngs", group=SEARCH)
    refine_steps: int = option(
        7, range=at_least(0), cli="--refine", group=SEARCH,
        help="points per axis of the finer grid spanning one coarse step around the best ({default}; 0: none)")
    # the simulation of each run (ThermoformInputs fields); coarse sheet by default
    youngs_modulus_mpa: float = same_option(ThermoformInputs, "youngs_modulus_mpa", help="Y when it is not fitted",
                                            group=RUN)
    poisson: float = same_option(ThermoformInputs, "poisson", group=RUN)
    thickness_mm: float = same_option(ThermoformInputs, "thickness_mm", group=RUN)
    max_area_mm2: float = same_option(
        ThermoformInputs, "max_area_mm2", 8.0, group=RUN,
        help=f"max triangle area, mm² ({{default}}; the thesis forms at {default_of(ThermoformInputs, 'max_area_mm2'):g})")
    sheet_size_mm: float | None = same_option(
        ThermoformInputs, "sheet_size_mm", group=RUN, default_text=None,
        help=f"free inflation: clamped circle diameter (work area); grid nodes: printed sheet side ({PRINTED_SHEET_MM:g})")
    work_area_mm: float = same_option(ThermoformInputs, "work_area_mm", group=RUN)
    pressure_pa: float | None = same_option(
        ThermoformInputs, "pressure_pa", group=RUN,
        default_text=f"grid nodes: {FORMING_PRESSURE_PA:g}; free inflation: the largest measured")
    pressure_steps: int = same_option(
        ThermoformInputs, "pressure_steps", group=RUN,
        help="steps of the pressure ramp ({default}); use the schedule the measurement was made with")
    hold_steps: int = same_option(ThermoformInputs, "hold_steps", group=RUN, help="grid nodes: max steps at full pressure")
    friction: float = same_option(ThermoformInputs, "friction", group=RUN, help="grid nodes: Coulomb μ")
    sdf_voxel_mm: float = same_option(ThermoformInputs, "sdf_voxel_mm", group=RUN, help="grid nodes: SDF voxel size")
    stick_on_contact: bool = same_option(ThermoformInputs, "stick_on_contact", group=RUN,
                                         help="grid nodes: rough (FDM) mold")
    units: str = same_option(ThermoformInputs, "units", group=RUN)
    scale: float = same_option(ThermoformInputs, "scale", group=RUN)
    # (no auto: the measured nodes are in the frame of one orientation, the one the user gives)
    up: str | None = same_option(ThermoformInputs, "up", group=RUN, choices=tuple(model_io.UP_AXES),
                                 help=model_io.UP_HELP + " ({default})")
    base_cut: str = same_option(ThermoformInputs, "base_cut", group=RUN)
    rotate_deg: tuple[float, float, float] = same_option(
        ThermoformInputs, "rotate_deg", group=RUN, help="RX,RY,RZ degrees applied to the mold after --up, before placement ({default})")
    offset_mm: tuple[float, float] = same_option(
        ThermoformInputs, "offset_mm", group=RUN, help="DX,DY mm of the mold from the work-area centre ({default})")
    # execution
    workers: int | None = option(None, range=at_least(1), default_text="every core", help="local worker processes",
                                 cli="--workers", group=EXECUTION)
    scheduler: str | None = option(
        None, cli="--scheduler", metavar="SCHEDULER", group=EXECUTION,
        help="Dask distributed scheduler ADDRESS (tcp://host:8786) instead of the local pool; workers need fabsim "
             "installed")
    cache_dir: str | None = option(
        None, cli="--cache", group=EXECUTION,
        help="folder of finished runs, one JSON per parameter point (default: DIR.cache next to --out); a repeated "
             "or interrupted fit reuses them")

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def validate(self) -> None:
        for name in ("sigma0_range_pa", "hardening_range_pa", "youngs_range_mpa"):
            lo, hi = getattr(self, name)
            opt = option_name(FitInputs, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise InputError(None, f"{opt} must be LO,HI with 0 < LO <= HI, finite (got {lo},{hi})")
        for name in ("sigma0_steps", "hardening_steps", "youngs_steps"):
            if getattr(self, name) < 1:
                raise InputError(None, f"{option_name(FitInputs, name)} must be >= 1")
        if self.refine_steps < 0:
            raise InputError(None, "--refine must be >= 0")
        if self.workers is not None and self.workers < 1:
            raise InputError(None, "--workers must be >= 1")


@dataclass
class Measurement:
    kind: str                              # 'inflation' | 'grid'
    path: str
    pressure_pa: np.ndarray | None = None  # (n,)
    apex_mm: np.ndarray | None = None      # (n,)
    uv_mm: np.ndarray | None = None        # (n,2)
    xyz_mm: np.ndarray | None = None       # (n,3)
    lines: np.ndarray | None = None        # file line of each row

    @property
    def n(self) -> int:
        return len(self.pressure_pa if self.kind == "inflation" else self.uv_mm)


@dataclass
class FitResult:
    inputs: FitInputs
    measurement: Measurement
    report: Report
    best: dict
    stages: list[dict]                     # coarse, fine: axes and errors
    runs: list[dict]                       # every run: params, error_mm, cached, ok
    fit: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- input


def read_measurement(path: str | Path) -> Measurement:
    """Read a measurement CSV; every problem is an InputError naming the file and line."""
    path = Path(path)
    text = read_input_text(path, "measurement file", TABLE_FILE_LIMIT, encoding="utf-8-sig")
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))]
    rows = [(n, [c.strip() for c in r]) for n, r in rows if r and any(c.strip() for c in r)
            and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(path, "line 1: empty file; expected a header line "
                               f"'{','.join(INFLATION_COLUMNS)}' or '{','.join(GRID_COLUMNS)}'")
    head_line, header = rows[0]
    names = [h.lower() for h in header]
    if all(c in names for c in INFLATION_COLUMNS):
        kind, cols = "inflation", INFLATION_COLUMNS
    elif all(c in names for c in GRID_COLUMNS):
        kind, cols = "grid", GRID_COLUMNS
    else:
        def missing(want):
            return [c for c in want if c not in names]
        mi, mg = missing(INFLATION_COLUMNS), missing(GRID_COLUMNS)
        # name what is missing for the kind the header comes closest to
        want, miss = (INFLATION_COLUMNS, mi) if len(mi) <= len(mg) else (GRID_COLUMNS, mg)
        raise InputError(path, f"line {head_line}: missing column(s) {', '.join(miss)} (header: "
                               f"'{','.join(header)}'; a measurement needs '{','.join(want)}', or "
                               f"'{','.join(GRID_COLUMNS if want is INFLATION_COLUMNS else INFLATION_COLUMNS)}')")
    idx = [names.index(c) for c in cols]
    data, lines = [], []
    for n, r in rows[1:]:
        if len(r) < len(header):
            raise InputError(path, f"line {n}: {len(r)} field(s), the header has {len(header)}")
        vals = []
        for c, k in zip(cols, idx):
            try:
                v = float(r[k])
            except ValueError:
                raise InputError(path, f"line {n}: column {c} is not a number ('{r[k]}')") from None
            if not math.isfinite(v):
                raise InputError(path, f"line {n}: column {c} is not a finite number ('{r[k]}')")
            vals.append(v)
        data.append(vals)
        lines.append(n)
    if not data:
        raise InputError(path, f"line {head_line}: a header but no data rows")
    a = np.asarray(data, dtype=np.float64)
    lines = np.asarray(lines)
    if kind == "inflation":
        bad = np.nonzero(a[:, 0] < 0)[0]
        if bad.size:
            raise InputError(path, f"line {lines[bad[0]]}: pressure_pa must be >= 0 (got {a[bad[0], 0]:g})")
        if not np.any(a[:, 0] > 0):
            raise InputError(path, f"line {lines[0]}: every pressure is 0; nothing to fit")
        return Measurement("inflation", str(path), pressure_pa=a[:, 0], apex_mm=a[:, 1], lines=lines)
    return Measurement("grid", str(path), uv_mm=a[:, :2], xyz_mm=a[:, 2:5], lines=lines)


def log_axis(lo: float, hi: float, n: int) -> np.ndarray:
    if n == 1 or lo == hi:
        return np.array([math.sqrt(lo * hi)] if n == 1 else np.full(n, lo))
    return np.geomspace(lo, hi, n)


def _fine_axis(axis: np.ndarray, i: int, n: int) -> np.ndarray:
    """`n` log-spaced points from one coarse step below to one above axis[i]
    (clipped to the searched range); with n odd and i interior, axis[i] is one of them."""
    if len(axis) == 1 or n <= 1:
        return np.array([axis[i]])
    lo, hi = axis[max(i - 1, 0)], axis[min(i + 1, len(axis) - 1)]
    if i == 0 or i == len(axis) - 1:
        # at the edge: keep the best point, span the side that lies inside the range
        m = max(2, (n + 1) // 2)
        return np.geomspace(lo, hi, m)
    return np.geomspace(lo, hi, n)


# --------------------------------------------------------------------------- one run (worker side)


# the modules a forming run depends on: a change in any of them (or in the
# native core) is a different simulation, so cached runs are not reused
_RUN_MODULE_PREFIXES = ("thermo", "sheet_", "mold_", "air_", "vents", "hencky", "pattern_", "ply_io")
_FINGERPRINT: str | None = None


def code_fingerprint() -> str:
    """Hash of the native core and the simulation's Python modules (cached per process)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        h = hashlib.sha256(__version__.encode())
        files = [Path(_core.__file__)]
        here = Path(__file__).resolve().parent
        files += sorted(p for p in here.glob("*.py") if p.name.startswith(_RUN_MODULE_PREFIXES))
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        _FINGERPRINT = h.hexdigest()[:16]
    return _FINGERPRINT


def _run_key(task: dict) -> str:
    """Hash of everything that determines a run's result (not the measured values)."""
    keyed = {k: v for k, v in task.items() if k not in ("mold_path",)}
    keyed["code"] = code_fingerprint()
    blob = json.dumps(plain(keyed), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _thermoform_inputs(task: dict, mold_path: str | None):
    kw = dict(task["thermoform"])
    kw["rotate_deg"] = tuple(kw["rotate_deg"])
    kw["offset_mm"] = tuple(kw["offset_mm"])
    return ThermoformInputs(mold_path=mold_path, preview=False, threads=1, **kw)


def evaluate_run(task: dict, mold_path: str | None = None) -> dict:
    """One simulation for one parameter point; returns its observable.

    inflation: the simulated apex curve (pressure_pa, apex_height_mm per step);
    grid: the formed position of each measured node. Never raises for a failed
    simulation: the failure is the result (ok False, the message), so that a
    diverging corner of the grid is recorded once and not retried on resume.
    """
    os.environ["FABSIM_THREADS"] = "1"
    _core.set_num_threads(1)
    t0 = time.perf_counter()
    out: dict[str, Any] = {"params": task["params"], "ok": True}
    try:
        result = thermoform(_thermoform_inputs(task, mold_path or task.get("mold_path")))
        if task["kind"] == "inflation":
            fi = result.report.data["free_inflation"]
            out["observable"] = {"pressure_pa": [float(p) for p in fi["pressure_pa"]],
                                 "apex_height_mm": [float(a) for a in fi["apex_height_mm"]]}
        else:
            pos = map_nodes_to_formed(result.sheet.rest_xy, result.sheet.faces, result.x_formed,
                                      np.asarray(task["nodes_uv_mm"], dtype=np.float64))
            out["observable"] = {"nodes_xyz_mm": pos.tolist()}
        out["sheet_vertices"] = int(len(result.x_formed))
        out["warnings"] = list(result.report.data.get("warnings", []))
    except FabsimError as exc:   # SolverError and friends: this point of the grid does not form
        out.update(ok=False, failure=exc.one_line())
    out["seconds"] = time.perf_counter() - t0
    out["threads"] = int(_core.get_num_threads())
    return out


def evaluate_run_shipped(task: dict, mold_bytes: bytes | None) -> dict:
    """Dask worker entry: the mold travels as bytes (scattered once), so the
    workers need no shared file system; it is written once per worker."""
    mold_path = None
    if mold_bytes is not None:
        import tempfile

        d = Path(tempfile.gettempdir()) / "fabsim-fit-molds"
        d.mkdir(parents=True, exist_ok=True)
        p = d / f"{task['mold_sha256']}{task['mold_suffix']}"
        if not p.exists():
            tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
            tmp.write_bytes(mold_bytes)
            os.replace(tmp, p)
        mold_path = str(p)
    return evaluate_run(task, mold_path)


def locate_points(rest_xy: np.ndarray, faces: np.ndarray, points: np.ndarray,
                  chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Triangle and barycentric coordinates of 2D points in a flat mesh; -1 when outside.

    Brute force in chunks (nodes × triangles), exact for a point on an edge
    (the first containing triangle wins); a point just outside (rounding) goes
    to the nearest triangle within 1e-9 of its size."""
    a = rest_xy[faces[:, 0]]
    e1 = rest_xy[faces[:, 1]] - a
    e2 = rest_xy[faces[:, 2]] - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri = np.full(len(points), -1, np.int64)
    bary = np.zeros((len(points), 3))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk]
        d = p[:, None, :] - a[None, :, :]
        l1 = (d[..., 0] * e2[None, :, 1] - d[..., 1] * e2[None, :, 0]) / det[None]
        l2 = (e1[None, :, 0] * d[..., 1] - e1[None, :, 1] * d[..., 0]) / det[None]
        l0 = 1.0 - l1 - l2
        worst = np.minimum(np.minimum(l0, l1), l2)
        k = np.argmax(worst, axis=1)
        ok = worst[np.arange(len(p)), k] >= -1e-9
        rows = np.arange(len(p))
        tri[s:s + chunk] = np.where(ok, k, -1)
        b = np.stack([l0[rows, k], l1[rows, k], l2[rows, k]], axis=1)
        b = np.clip(b, 0.0, None)
        bary[s:s + chunk] = b / b.sum(axis=1, keepdims=True)
    return tri, bary


def map_nodes_to_formed(rest_xy: np.ndarray, faces: np.ndarray, x_formed: np.ndarray,
                        uv: np.ndarray) -> np.ndarray:
    """Flat sheet point (u, v) → the same material point on the formed sheet."""
    tri, bary = locate_points(np.asarray(rest_xy, np.float64), np.asarray(faces), uv)
    if np.any(tri < 0):
        raise InputError(None, f"{int((tri < 0).sum())} grid node(s) lie outside the simulated sheet")
    return np.asarray(_core.interpolate_on_triangles(
        np.ascontiguousarray(x_formed, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int32),
        np.ascontiguousarray(tri, dtype=np.int32), np.ascontiguousarray(bary, dtype=np.float64)))


def _finite_rows(value, n: int | None, width: int | None) -> bool:
    """`value` is a list of n (any n >= 1 when None) finite numbers, or of lists of `width` of them."""
    if not isinstance(value, list) or not value or (n is not None and len(value) != n):
        return False
    rows = value if width is not None else [value]
    return all(isinstance(r, list) and (width is None or len(r) == width)
               and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in r)
               for r in rows)


def cached_run_fits(data, key: str, task: dict) -> bool:
    """A cache entry is used only when it is the run of this task: its key (the hash of
    every input of the run, _run_key) and its parameters are the task's, and its result
    has the shape this measurement needs. Anything else (an entry of another fit copied
    in, an edited or truncated one) is redone, as a damaged entry is."""
    if not (isinstance(data, dict) and data.get("key") == key and data.get("params") == task["params"]
            and isinstance(data.get("ok"), bool)):
        return False
    if not data["ok"]:
        return isinstance(data.get("failure"), str)
    obs = data.get("observable")
    if not isinstance(obs, dict) or not isinstance(data.get("warnings", []), list):
        return False
    if task["kind"] == "inflation":
        p, w = obs.get("pressure_pa"), obs.get("apex_height_mm")
        return _finite_rows(p, None, None) and _finite_rows(w, len(p), None)
    return _finite_rows(obs.get("nodes_xyz_mm"), len(task["nodes_uv_mm"]), 3)


# --------------------------------------------------------------------------- error of one run


def run_error_mm(meas: Measurement, observable: dict) -> float:
    if meas.kind == "inflation":
        p = np.r_[0.0, observable["pressure_pa"]]
        w = np.r_[0.0, observable["apex_height_mm"]]
        sim = np.interp(meas.pressure_pa, p, w)
        return float(np.sqrt(np.mean((sim - meas.apex_mm) ** 2)))
    x = np.asarray(observable["nodes_xyz_mm"], dtype=np.float64)
    return float(np.sqrt(np.mean(np.sum((x - meas.xyz_mm) ** 2, axis=1))))


# --------------------------------------------------------------------------- the search


class _Runner:
    """Runs tasks through the cache and a process pool or a Dask cluster."""

    def __init__(self, inputs: FitInputs, mold_bytes: bytes | None, progress: Progress,
                 cancel: Callable[[], bool]):
        self.inputs = inputs
        self.mold_bytes = mold_bytes
        self.progress = progress
        self.cancel = cancel
        self.cache = Path(inputs.cache_dir) if inputs.cache_dir else None
        self.new_runs = 0
        self.cached_runs = 0
        self.run_seconds = 0.0
        self.pool = None
        self.client = None
        self.mold_future = None
        self.done_total = 0
        self.planned_total = 0
        self.sim_warnings: dict[str, None] = {}   # distinct messages, in order
        self.warned_runs: set[str] = set()
        self.memo: dict[str, dict] = {}            # this fit's runs (a fine grid repeats coarse points)
        self.sheet_vertices = None

    # cache -------------------------------------------------------------
    def _cache_file(self, key: str) -> Path | None:
        return None if self.cache is None else self.cache / f"{key}.json"

    def _load_cached(self, key: str, task: dict) -> dict | None:
        f = self._cache_file(key)
        if f is None or not f.is_file():
            return None
        try:
            data = json.loads(f.read_text())
        except (OSError, ValueError, RecursionError):
            return None   # a damaged entry is simply redone
        return data if cached_run_fits(data, key, task) else None

    def _store(self, key: str, result: dict) -> None:
        f = self._cache_file(key)
        if f is None:
            return
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp = f.with_name(f".{f.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(plain({**result, "key": key}), allow_nan=False))
        os.replace(tmp, f)

    # executors ---------------------------------------------------------
    def _start(self) -> None:
        if self.inputs.scheduler:
            if self.client is None:
                try:
                    from distributed import Client
                except ImportError as exc:  # pragma: no cover - a dependency
                    raise InputError(None, f"--scheduler needs the 'distributed' package ({exc})") from None
                try:
                    self.client = Client(self.inputs.scheduler, timeout=15)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise InputError(None, f"--scheduler {self.inputs.scheduler}: cannot connect ({exc})") from None
                if self.mold_bytes is not None:
                    self.mold_future = self.client.scatter(self.mold_bytes, broadcast=True)
        elif self.pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            n = self.inputs.workers or _cpu_count()
            # spawn, not fork: the parent may already run OpenMP threads, and a
            # forked child of a threaded OpenMP runtime can hang
            self.pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                            initializer=_worker_init)

    def close(self, abort: bool = False) -> None:
        if self.pool is not None:
            if abort:
                procs = list(getattr(self.pool, "_processes", {}).values())
                self.pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:          # our own workers: stop the runs in flight
                    if p.is_alive():
                        p.terminate()
                for p in procs:
                    p.join(timeout=5)
            else:
                self.pool.shutdown(wait=True)
            self.pool = None
        if self.client is not None:
            self.client.close()
            self.client = None

    def workers(self) -> int:
        if self.inputs.scheduler:
            return int(sum(self.client.nthreads().values())) if self.client is not None else 0
        return self.inputs.workers or _cpu_count()

    # running -----------------------------------------------------------
    def run(self, tasks: list[dict], stage: str) -> list[dict]:
        results: list[dict | None] = [None] * len(tasks)
        todo = []
        for i, t in enumerate(tasks):
            key = _run_key(t)
            hit = self.memo.get(key) or self._load_cached(key, t)
            if hit is not None:
                hit = {**hit, "cached": True}
                self.memo[key] = hit
                results[i] = hit
                self.cached_runs += 1
                self.done_total += 1
            else:
                todo.append((i, key, t))
        self._tick(stage, None)
        if todo:
            self._start()
            if self.client is not None:
                self._run_dask(todo, results, stage)
            else:
                self._run_pool(todo, results, stage)
        return results  # type: ignore[return-value]

    def _finish_one(self, i: int, key: str, res: dict, results: list, stage: str) -> None:
        res["cached"] = False
        self._store(key, res)
        self.memo[key] = res
        results[i] = res
        self.new_runs += 1
        self.done_total += 1
        self.run_seconds += float(res.get("seconds", 0.0))
        self._tick(stage, res)

    def _tick(self, stage: str, res: dict | None) -> None:
        frac = self.done_total / max(self.planned_total, 1)
        msg = f"{stage} grid: {self.done_total}/{self.planned_total} runs"
        if res is not None:
            p = res["params"]
            msg += f" (σ0 {p['sigma0_pa']:.4g} Pa, K {p['hardening_pa']:.4g} Pa"
            msg += f", Y {p['youngs_mpa']:.3g} MPa)" if self.inputs.fit_youngs else ")"
        self.progress(min(0.95, 0.02 + 0.93 * frac), msg)

    def _run_pool(self, todo, results, stage) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait

        futs = {self.pool.submit(evaluate_run, t): (i, key) for i, key, t in todo}
        pending = set(futs)
        try:
            while pending:
                if self.cancel():
                    raise self._cancelled(stage)
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:
                    i, key = futs[f]
                    self._finish_one(i, key, f.result(), results, stage)
        except KeyboardInterrupt:
            self.close(abort=True)
            raise self._cancelled(stage) from None
        except BaseException:
            self.close(abort=True)
            raise

    def _run_dask(self, todo, results, stage) -> None:
        from distributed import as_completed

        futs = []
        index = {}
        for i, key, t in todo:
            f = self.client.submit(evaluate_run_shipped, t, self.mold_future, key=f"fabsim-fit-{key}", pure=False)
            futs.append(f)
            index[f.key] = (i, key)
        ac = as_completed(futs)
        try:
            while not ac.is_empty():
                if self.cancel():
                    raise self._cancelled(stage)
                batch = ac.next_batch(block=False) if ac.has_ready() else []
                if not batch:
                    time.sleep(0.1)
                    continue
                for f in batch:
                    i, key = index[f.key]
                    self._finish_one(i, key, f.result(), results, stage)
        except KeyboardInterrupt:
            self.client.cancel(futs)
            self.close(abort=True)
            raise self._cancelled(stage) from None
        except BaseException:
            self.client.cancel(futs)
            self.close(abort=True)
            raise

    def _cancelled(self, stage: str) -> Cancelled:
        kept = (f"kept in {self.cache}: a rerun resumes there" if self.cache is not None
                else "no --cache: they are lost")
        return Cancelled(f"cancelled during the {stage} grid after {self.done_total} of {self.planned_total} runs "
                         f"({kept})")


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _worker_init() -> None:
    """Each pool process runs one single-threaded simulation at a time; Ctrl-C
    goes to the parent, which stops the pool (no tracebacks from every worker)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["FABSIM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"

    _core.set_num_threads(1)


def _thermoform_fields(inputs: FitInputs, meas: Measurement) -> dict:
    """ThermoformInputs fields shared by every run (no σ0, K, Y: those are the params)."""
    common = dict(poisson=inputs.poisson, thickness_mm=inputs.thickness_mm, max_area_mm2=inputs.max_area_mm2,
                  work_area_mm=inputs.work_area_mm, pressure_steps=inputs.pressure_steps)
    if meas.kind == "inflation":
        p_max = float(meas.pressure_pa.max()) if inputs.pressure_pa is None else float(inputs.pressure_pa)
        common.update(no_mold=True, sheet_shape="circle", sheet_size_mm=inputs.sheet_size_mm,
                      pressure_pa=p_max, hold_steps=0, units="mm", scale=1.0, up=None,
                      rotate_deg=(0.0, 0.0, 0.0), offset_mm=(0.0, 0.0))
    else:
        common.update(no_mold=False, sheet_shape="square", sheet_size_mm=inputs.sheet_size_mm,
                      pressure_pa=inputs.pressure_pa, hold_steps=inputs.hold_steps, friction=inputs.friction,
                      sdf_voxel_mm=inputs.sdf_voxel_mm, stick_on_contact=inputs.stick_on_contact,
                      units=inputs.units, scale=inputs.scale, up=inputs.up, base_cut=inputs.base_cut,
                      rotate_deg=tuple(inputs.rotate_deg), offset_mm=tuple(inputs.offset_mm))
    return common


def _check_setup(inputs: FitInputs, meas: Measurement, tf: dict) -> tuple[bytes | None, str | None]:
    """Validate everything the runs need before any run starts: the mold loads,
    the sheet options make sense, every node lies on the simulated sheet, the
    search's runs fit in memory."""
    resource_guard.check([grid_need(inputs, meas.n)])
    probe = ThermoformInputs(mold_path=inputs.mold_path if meas.kind == "grid" else None,
                             yield_stress_pa=220.0, hardening_pa=1000.0,
                             youngs_modulus_mpa=inputs.youngs_modulus_mpa, preview=False, **{
                                 k: (tuple(v) if isinstance(v, list) else v) for k, v in tf.items()})
    probe.validate()
    if meas.kind == "inflation":
        top = float(meas.pressure_pa.max())
        if tf["pressure_pa"] < top:
            k = int(np.argmax(meas.pressure_pa))
            raise InputError(meas.path, f"line {meas.lines[k]}: pressure {top:g} Pa is above --pressure "
                                        f"{tf['pressure_pa']:g} Pa, the end of the simulated ramp")
        return None, None

    model_io.load_mold(inputs.mold_path, units=inputs.units, scale=inputs.scale, rotate_deg=inputs.rotate_deg,
                      offset_mm=inputs.offset_mm, work_area_mm=inputs.work_area_mm, up=inputs.up,
                      base_cut_setting=inputs.base_cut)
    half = 0.5 * inputs.work_area_mm
    out = np.nonzero(np.any(np.abs(meas.uv_mm) > half, axis=1))[0]
    if out.size:
        k = out[0]
        raise InputError(meas.path, f"line {meas.lines[k]}: node (u, v) = ({meas.uv_mm[k, 0]:g}, "
                                    f"{meas.uv_mm[k, 1]:g}) mm is outside the formed part of the sheet "
                                    f"(|u|, |v| <= {half:g} mm, the clamp opening centred at 0)")
    data = Path(inputs.mold_path).read_bytes()
    return data, hashlib.sha256(data).hexdigest()


def grid_need(inputs: FitInputs, measured_points: int) -> resource_guard.Need:
    """The search's runs (resource_guard): each keeps its task and its result in memory."""
    n_fine = inputs.refine_steps if inputs.refine_steps > 1 else 0
    runs = inputs.sigma0_steps * inputs.hardening_steps * (inputs.youngs_steps if inputs.fit_youngs else 1) \
        + n_fine * n_fine * (n_fine if inputs.fit_youngs else 1)
    grid = f"{inputs.sigma0_steps},{inputs.hardening_steps}"
    what = (f"the fit grid (--grid {grid}" + (f", --youngs-steps {inputs.youngs_steps}" if inputs.fit_youngs else "")
            + f", --refine {inputs.refine_steps})")
    return resource_guard.Need(what, runs, "runs", RUN_BYTES + RUN_BYTES_PER_POINT * measured_points, indexed=False)


def _tasks(kind: str, tf: dict, points: list[tuple[float, float, float]], extra: dict) -> list[dict]:
    tasks = []
    for s0, k, y in points:
        t = {"kind": kind, "format": CACHE_FORMAT,
             "params": {"sigma0_pa": float(s0), "hardening_pa": float(k), "youngs_mpa": float(y)},
             "thermoform": {**tf, "yield_stress_pa": float(s0), "hardening_pa": float(k),
                            "youngs_modulus_mpa": float(y)}}
        t.update(extra)
        tasks.append(t)
    return tasks


def fit_material(inputs: FitInputs, progress: Progress | None = None,
                 cancel: Callable[[], bool] | None = None) -> FitResult:
    """Grid search of (σ0, K[, Y]) against a measurement. Writes only cache files."""
    progress = progress or (lambda f, m: None)
    cancel = cancel or (lambda: False)
    inputs.validate()
    rep = Report("fit_material", inputs.as_dict())
    with rep.stage("read_measurement"):
        meas = read_measurement(inputs.measurement_path)
        if meas.kind == "grid" and not inputs.mold_path:
            raise InputError(meas.path, "a grid-node measurement (u_mm,v_mm,x_mm,y_mm,z_mm) needs --mold FILE, "
                                        "the mold the sheet was formed over")
        if meas.kind == "inflation" and inputs.mold_path:
            rep.warn("--mold is ignored for a free-inflation measurement (the bubble test has no mold)")
        tf = _thermoform_fields(inputs, meas)
        mold_bytes, mold_sha = _check_setup(inputs, meas, tf)
    progress(0.01, f"read {meas.n} measured {'pressures' if meas.kind == 'inflation' else 'grid nodes'}")
    extra: dict[str, Any] = {}
    if meas.kind == "grid":
        extra = {"nodes_uv_mm": meas.uv_mm.tolist(), "mold_sha256": mold_sha,
                 "mold_suffix": Path(inputs.mold_path).suffix.lower(), "mold_path": str(Path(inputs.mold_path).resolve())}
    s_axis = log_axis(*inputs.sigma0_range_pa, inputs.sigma0_steps)
    k_axis = log_axis(*inputs.hardening_range_pa, inputs.hardening_steps)
    y_axis = (log_axis(*inputs.youngs_range_mpa, inputs.youngs_steps) if inputs.fit_youngs
              else np.array([inputs.youngs_modulus_mpa]))
    runner = _Runner(inputs, mold_bytes, progress, cancel)
    n_fine = inputs.refine_steps
    fine_guess = (n_fine * n_fine * (n_fine if inputs.fit_youngs else 1)) if n_fine > 1 else 0
    runner.planned_total = len(s_axis) * len(k_axis) * len(y_axis) + fine_guess
    all_runs: list[dict] = []
    stages: list[dict] = []
    try:
        axes = (y_axis, s_axis, k_axis)
        with rep.stage("coarse_grid"):
            err, runs = _grid(runner, meas, tf, extra, axes, "coarse")
        stages.append(_stage_record("coarse", axes, err))
        all_runs += runs
        best_idx = _argmin(err)
        if n_fine > 1 and np.isfinite(err[best_idx]):
            iy, is_, ik = best_idx
            f_axes = (_fine_axis(y_axis, iy, n_fine) if inputs.fit_youngs else y_axis,
                      _fine_axis(s_axis, is_, n_fine), _fine_axis(k_axis, ik, n_fine))
            runner.planned_total = runner.done_total + int(np.prod([len(a) for a in f_axes]))
            with rep.stage("fine_grid"):
                f_err, f_runs = _grid(runner, meas, tf, extra, f_axes, "fine")
            stages.append(_stage_record("fine", f_axes, f_err))
            all_runs += f_runs
        workers = runner.workers()
    finally:
        runner.close()
    ok_runs = [r for r in all_runs if r["ok"] and r["error_mm"] is not None]
    if not ok_runs:
        raise FabsimError("every simulation of the grid failed; nothing to fit (see the cache files for the "
                          f"messages; first: {all_runs[0].get('failure') if all_runs else 'no runs'})")
    best_run = min(ok_runs, key=lambda r: r["error_mm"])
    best = {**best_run["params"], "rms_error_mm": best_run["error_mm"]}
    coarse = stages[0]
    step = {"sigma0_ratio": _ratio(coarse["sigma0_pa"]), "hardening_ratio": _ratio(coarse["hardening_pa"]),
            "youngs_ratio": _ratio(coarse["youngs_mpa"])}
    _warn_edges(rep, inputs, best, s_axis, k_axis, y_axis)
    failed = [r for r in all_runs if not r["ok"]]
    if failed:
        rep.warn(f"{len(failed)} of {len(all_runs)} runs failed to form (error recorded as none; first: "
                 f"{failed[0]['failure']})")
    sens = _sensitivity(stages[0], best_idx)
    if sens is not None and sens < 0.05:
        rep.warn(f"K is poorly determined by this measurement: across the whole K range at the best σ0 the "
                 f"RMS error changes by only {100 * sens:.1f} %; a measurement with larger strains (higher "
                 "pressure, deeper mold) constrains it better")
    rep.operator("grid_search", True, f"log-spaced {len(s_axis)} σ0 x {len(k_axis)} K"
                 + (f" x {len(y_axis)} Y" if inputs.fit_youngs else "") + " (thesis §4.6: 20 x 20)")
    rep.operator("refinement", len(stages) > 1, f"a finer {n_fine}-point-per-axis grid spanning one coarse step "
                 "around the best" if len(stages) > 1 else "--refine 0 (or no successful coarse run)")
    rep.operator("youngs_fit", inputs.fit_youngs, "--fit-youngs" if inputs.fit_youngs else
                 f"Y held at {inputs.youngs_modulus_mpa} MPa (--fit-youngs to search it)")
    rep.operator("simulation", True, ("free inflation of a clamped circle (thermoform --no-mold) up to "
                                      f"{tf['pressure_pa']:g} Pa in {inputs.pressure_steps} steps")
                 if meas.kind == "inflation" else
                 f"forming over {inputs.mold_path} (thermoform), grid nodes carried by barycentric coordinates")
    rep.update("mesh", {"sheet_vertices": runner.sheet_vertices, "max_area_mm2": inputs.max_area_mm2,
                        "measured_points": meas.n})
    rep.update("runs", {"total": len(all_runs), "new": runner.new_runs, "from_cache": runner.cached_runs,
                        "code_fingerprint": code_fingerprint(),
                        "failed": len(failed), "simulation_seconds": runner.run_seconds,
                        "executor": "dask" if inputs.scheduler else "process_pool", "workers": workers,
                        "scheduler": inputs.scheduler, "cache_dir": inputs.cache_dir})
    rep.set("best", best)
    rep.update("error", {"best_rms_mm": best["rms_error_mm"], "grid_step": step})
    if runner.warned_runs:
        examples = list(runner.sim_warnings)
        rep.warn(f"{len(runner.warned_runs)} of {len(all_runs)} simulations reported warnings "
                 f"({len(examples)} distinct; in fit.json 'simulation_warnings'); first: {examples[0]}")
    fit = {"measurement": {"path": meas.path, "kind": meas.kind, "points": meas.n},
           "best": best, "grid_step": step, "stages": stages, "runs": all_runs,
           "simulation": tf, "simulation_warnings": list(runner.sim_warnings)[:100], "error_definition": ("RMS of apex height differences at the measured pressures, mm"
                                                  if meas.kind == "inflation" else
                                                  "RMS 3D distance between simulated and measured grid nodes, mm")}
    progress(0.96, f"best σ0 {best['sigma0_pa']:.4g} Pa, K {best['hardening_pa']:.4g} Pa, "
                   f"RMS {best['rms_error_mm']:.4g} mm")
    return FitResult(inputs=inputs, measurement=meas, report=rep, best=best, stages=stages, runs=all_runs, fit=fit)


def _grid(runner: _Runner, meas: Measurement, tf: dict, extra: dict, axes, stage: str):
    y_axis, s_axis, k_axis = axes
    points = [(s, k, y) for y in y_axis for s in s_axis for k in k_axis]
    results = runner.run(_tasks(meas.kind, tf, points, extra), stage)
    err = np.full((len(y_axis), len(s_axis), len(k_axis)), np.inf)
    runs = []
    for n, res in enumerate(results):
        iy, rest = divmod(n, len(s_axis) * len(k_axis))
        is_, ik = divmod(rest, len(k_axis))
        e = run_error_mm(meas, res["observable"]) if res["ok"] else math.inf
        err[iy, is_, ik] = e
        if res.get("sheet_vertices"):
            runner.sheet_vertices = res["sheet_vertices"]
        if res.get("warnings"):
            runner.warned_runs.add(_run_key_of(res))
            for w in res["warnings"]:
                runner.sim_warnings.setdefault(w[:300], None)
        runs.append({"stage": stage, "params": res["params"], "error_mm": e if math.isfinite(e) else None,
                     "ok": bool(res["ok"]), "failure": res.get("failure"), "cached": bool(res.get("cached")),
                     "seconds": res.get("seconds"), "threads": res.get("threads")})
    return err, runs


def _run_key_of(res: dict) -> str:
    p = res["params"]
    return f"{p['sigma0_pa']!r},{p['hardening_pa']!r},{p['youngs_mpa']!r}"


def _stage_record(name: str, axes, err: np.ndarray) -> dict:
    y_axis, s_axis, k_axis = axes
    e = np.where(np.isfinite(err), err, np.nan)
    return {"name": name, "youngs_mpa": y_axis.tolist(), "sigma0_pa": s_axis.tolist(),
            "hardening_pa": k_axis.tolist(),
            "error_mm": plain(e),  # [iY][iσ0][iK]
            "error_layout": "error_mm[i_youngs][i_sigma0][i_hardening], mm; null: the run failed"}


def _argmin(err: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(i) for i in np.unravel_index(int(np.argmin(err)), err.shape))  # type: ignore[return-value]


def _ratio(axis: list[float]) -> float | None:
    return float(axis[1] / axis[0]) if len(axis) > 1 else None


def _sensitivity(stage: dict, best_idx) -> float | None:
    e = np.asarray(stage["error_mm"], dtype=np.float64)
    iy, is_, _ = best_idx
    row = e[iy, is_]
    row = row[np.isfinite(row)]
    if row.size < 2 or row.max() <= 0:
        return None
    return float((row.max() - row.min()) / row.max())


def _warn_edges(rep: Report, inputs: FitInputs, best: dict, s_axis, k_axis, y_axis) -> None:
    checks = [("σ0", "sigma0_pa", s_axis, "--sigma0-range"), ("K", "hardening_pa", k_axis, "--hardening-range")]
    if inputs.fit_youngs:
        checks.append(("Y", "youngs_mpa", y_axis, "--youngs-range"))
    for name, key, axis, opt in checks:
        if len(axis) > 1 and (math.isclose(best[key], axis[0]) or math.isclose(best[key], axis[-1])):
            rep.warn(f"the best {name} = {best[key]:.4g} is on the edge of the searched range "
                     f"[{axis[0]:.4g}, {axis[-1]:.4g}]; widen {opt}")


# --------------------------------------------------------------------------- outputs


def plot_error_surface(result: FitResult, path: Path) -> None:
    """σ0 × K heat map of the coarse grid's RMS error (log axes; the slice at the
    best Y when Y is fitted), the fine grid's extent and the best point marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    coarse = result.stages[0]
    s = np.asarray(coarse["sigma0_pa"])
    k = np.asarray(coarse["hardening_pa"])
    y = np.asarray(coarse["youngs_mpa"])
    e = np.asarray(coarse["error_mm"], dtype=np.float64)
    iy = int(np.argmin(np.abs(np.log(y / result.best["youngs_mpa"]))))
    z = e[iy]  # (σ0, K)

    def edges(a):
        if len(a) == 1:
            return np.array([a[0] / 1.5, a[0] * 1.5])
        la = np.log(a)
        mid = 0.5 * (la[1:] + la[:-1])
        return np.exp(np.r_[la[0] - (mid[0] - la[0]), mid, la[-1] + (la[-1] - mid[-1])])

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    finite = z[np.isfinite(z)]
    pos = finite[finite > 0]
    norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if pos.size and pos.max() > pos.min() else None
    mesh = ax.pcolormesh(edges(k), edges(s), np.ma.masked_invalid(z), norm=norm, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label="RMS error, mm")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.tick_params(axis="x", labelrotation=30)
    ax.set_xlabel("K (hardening), Pa")
    ax.set_ylabel("σ0 (yield stress), Pa")
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    for axis, values in ((ax.xaxis, k), (ax.yaxis, s)):
        every = max(1, int(math.ceil(len(values) / 6)))
        axis.set_major_locator(FixedLocator(values[::every]))
        axis.set_major_formatter(matplotlib.ticker.FuncFormatter(
            lambda v, _: f"{v:.0f}" if v >= 100 else f"{v:.3g}"))
        axis.set_minor_locator(NullLocator())
        axis.set_minor_formatter(NullFormatter())
    if len(result.stages) > 1:
        fine = result.stages[1]
        fy = np.asarray(fine["youngs_mpa"])
        jy = int(np.argmin(np.abs(np.log(fy / result.best["youngs_mpa"]))))
        fe = np.asarray(fine["error_mm"], dtype=np.float64)[jy]
        fs, fk = np.meshgrid(fine["sigma0_pa"], fine["hardening_pa"], indexing="ij")
        ok = np.isfinite(fe)
        ax.scatter(fk[ok], fs[ok], c=fe[ok], cmap="viridis", norm=mesh.norm, marker="s", s=36,
                   edgecolors="0.85", linewidths=0.4, label="fine grid")
    b = result.best
    ax.plot([b["hardening_pa"]], [b["sigma0_pa"]], marker="*", markersize=16, color="red",
            markeredgecolor="white", linestyle="none",
            label=f"best: σ0 {b['sigma0_pa']:.4g} Pa, K {b['hardening_pa']:.4g} Pa")
    title = f"fit-material ({result.measurement.kind}): RMS {b['rms_error_mm']:.3g} mm"
    if result.inputs.fit_youngs:
        title += f"\nslice at Y = {y[iy]:.3g} MPa"
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_fit_outputs(result: FitResult, out_dir: str | Path, progress: Progress | None = None) -> dict:
    progress = progress or (lambda f, m: None)
    rep = result.report
    with atomic_output_dir(out_dir) as tmp:
        with rep.stage("write"):
            (tmp / "fit.json").write_text(json.dumps(plain(result.fit), indent=1, allow_nan=False))
            plot_error_surface(result, tmp / "error_surface.png")
        rep.set("files", ["fit.json", "error_surface.png"])
        data = rep.finish(ok=True)
        (tmp / "report.json").write_text(rep.to_json())
    progress(1.0, "done")
    return data


def run_fit_material(inputs: FitInputs, out_dir: str | Path, progress: Progress | None = None,
                     cancel: Callable[[], bool] | None = None) -> dict:
    result = fit_material(inputs, progress=progress, cancel=cancel)
    return write_fit_outputs(result, out_dir, progress=progress)


def default_cache_dir(out_dir: str | Path) -> Path:
    out = Path(out_dir).resolve()
    return out.with_name(out.name + ".cache")

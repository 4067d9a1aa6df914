"""`fabsim fit-material MEASUREMENT.csv ...`: the command-line front of
sim/thermoforming/fit_material.py (thesis §4.6: σ0 and K by brute-force grid search).

Kept out of cli.py so the fitting options live next to their pipeline; cli.py
only calls `add_fit_material_command(sub)`.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish, floats
from fabsim.sim.errors import InputError
from fabsim.sim.thermoforming.fit_material import default_cache_dir, FitInputs, run_fit_material


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two comma-separated numbers), got '{text}'") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise argparse.ArgumentTypeError(f"expected 0 < LO <= HI, finite, got '{text}'")
    return lo, hi


def _grid(text: str) -> tuple[int, int]:
    try:
        vals = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or NS,NK (integers), got '{text}'") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected N or NS,NK (integers >= 1), got '{text}'")
    return vals[0], vals[1]


def add_fit_material_command(sub) -> None:

    f = sub.add_parser(
        "fit-material",
        help="fit the sheet's σ0 and K (and Y) to a measurement by grid search (thesis §4.6)",
        description="Search the yield stress σ0 and hardening K (and Young's modulus Y with --fit-youngs) on a "
                    "log-spaced grid, then a finer grid around the best, against a measurement: a free-inflation "
                    "curve (CSV pressure_pa,apex_height_mm) or printed grid nodes formed over --mold (CSV "
                    "u_mm,v_mm,x_mm,y_mm,z_mm: flat-sheet position in the sheet frame centred at 0, measured 3D "
                    "position in the simulation's mold frame). Writes fit.json, error_surface.png, report.json.")
    f.add_argument("measurement", help="measurement CSV (header line naming the columns)")
    add_common(f)
    f.set_defaults(threads=None)
    f.add_argument("--mold", default=None, help="the mold the grid-node sheet was formed over (OBJ, PLY, STL, OFF, GLB)")
    g = f.add_argument_group("search (log-spaced; thesis σ0 = 220 Pa, K = 1000 Pa, Y = 1 MPa)")
    g.add_argument("--sigma0-range", type=_range, default=(22.0, 2200.0), help="σ0 range LO,HI, Pa (22,2200)")
    g.add_argument("--hardening-range", type=_range, default=(100.0, 10000.0), help="K range LO,HI, Pa (100,10000)")
    g.add_argument("--grid", type=_grid, default=(20, 20), help="grid points N or NS,NK over σ0 and K (20)")
    g.add_argument("--fit-youngs", action="store_true", help="search Y too")
    g.add_argument("--youngs-range", type=_range, default=(0.25, 4.0), help="Y range LO,HI with --fit-youngs, MPa (0.25,4)")
    g.add_argument("--youngs-steps", type=int, default=5, help="grid points over Y with --fit-youngs (5)")
    g.add_argument("--refine", type=int, default=7,
                   help="points per axis of the finer grid spanning one coarse step around the best (7; 0: none)")
    g = f.add_argument_group("simulation of each run (coarse sheet by default: each run must be cheap)")
    g.add_argument("--max-area", type=float, default=8.0, help="max triangle area, mm² (8; the thesis forms at 2)")
    g.add_argument("--youngs-modulus", type=float, default=1.0, help="Y when it is not fitted, MPa (1)")
    g.add_argument("--poisson", type=float, default=0.5, help="ν (0.5)")
    g.add_argument("--thickness", type=float, default=1.0, help="sheet thickness h0, mm (1)")
    g.add_argument("--sheet-size", type=float, default=None,
                   help="free inflation: clamped circle diameter (work area); grid nodes: printed sheet side (130), mm")
    g.add_argument("--work-area", type=float, default=110.0, help="clamp opening, mm (110)")
    g.add_argument("--pressure", type=float, default=None,
                   help="final pressure difference, Pa (grid nodes: 80000; free inflation: the largest measured)")
    g.add_argument("--pressure-steps", type=int, default=40,
                   help="steps of the pressure ramp (40); use the schedule the measurement was made with")
    g.add_argument("--hold-steps", type=int, default=60, help="grid nodes: max steps at full pressure (60)")
    g.add_argument("--friction", type=float, default=0.8, help="grid nodes: Coulomb μ (0.8)")
    g.add_argument("--sdf-voxel", type=float, default=2.0, help="grid nodes: SDF voxel size, mm (2)")
    g.add_argument("--stick-on-contact", action="store_true", help="grid nodes: rough (FDM) mold")
    g.add_argument("--units", default="mm", choices=["mm", "cm", "m", "in"], help="units of the mold file")
    g.add_argument("--scale", type=float, default=1.0, help="extra uniform scale of the mold")
    g.add_argument("--rotate", default="0,0,0", help="RX,RY,RZ degrees applied to the mold before placement")
    g.add_argument("--offset", default="0,0", help="DX,DY mm of the mold from the work-area centre")
    g = f.add_argument_group("execution")
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: every core)")
    g.add_argument("--scheduler", default=None,
                   help="Dask distributed scheduler ADDRESS (tcp://host:8786) instead of the local pool; "
                        "workers need fabsim installed")
    g.add_argument("--cache", default=None,
                   help="folder of finished runs, one JSON per parameter point (default: DIR.cache next to --out); "
                        "a repeated or interrupted fit reuses them")
    f.set_defaults(func=cmd_fit_material)


def fit_inputs_from_args(a: argparse.Namespace, out_dir: Path):
    if a.threads not in (None, 1):
        raise InputError(None, "--threads: fit-material runs one single-threaded simulation per worker; "
                               "use --workers N")
    return FitInputs(
        measurement_path=a.measurement, mold_path=a.mold, sigma0_range_pa=a.sigma0_range,
        hardening_range_pa=a.hardening_range, youngs_range_mpa=a.youngs_range, sigma0_steps=a.grid[0],
        hardening_steps=a.grid[1], youngs_steps=a.youngs_steps, fit_youngs=a.fit_youngs, refine_steps=a.refine,
        youngs_modulus_mpa=a.youngs_modulus, poisson=a.poisson, thickness_mm=a.thickness, max_area_mm2=a.max_area,
        sheet_size_mm=a.sheet_size, work_area_mm=a.work_area, pressure_pa=a.pressure,
        pressure_steps=a.pressure_steps, hold_steps=a.hold_steps, friction=a.friction, sdf_voxel_mm=a.sdf_voxel,
        stick_on_contact=a.stick_on_contact, units=a.units, scale=a.scale,
        rotate_deg=floats(a.rotate, 3, "--rotate"), offset_mm=floats(a.offset, 2, "--offset"),
        workers=a.workers, scheduler=a.scheduler,
        cache_dir=str(Path(a.cache).resolve()) if a.cache else str(default_cache_dir(out_dir)))


def cmd_fit_material(args) -> int:
    import sys

    out_dir = Path(args.out or "out/fit-material")
    inputs = fit_inputs_from_args(args, out_dir)
    report = run_fit_material(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    finish(report, out_dir, args)
    if not args.quiet:
        b = report["best"]
        runs = report["runs"]
        sys.stderr.write(f"fabsim: best σ0 = {b['sigma0_pa']:.4g} Pa, K = {b['hardening_pa']:.4g} Pa, "
                         f"Y = {b['youngs_mpa']:.4g} MPa, RMS error {b['rms_error_mm']:.4g} mm "
                         f"({runs['new']} new runs, {runs['from_cache']} from the cache)\n")
    return 0

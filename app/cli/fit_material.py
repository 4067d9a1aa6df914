"""`fabsim fit-material MEASUREMENT.csv ...`: the command-line front of
sim/thermoforming/fit_material.py (thesis §4.6: σ0 and K by brute-force grid search).

Kept out of cli.py so the fitting options live next to their pipeline; cli.py
only calls `add_fit_material_command(sub)`.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish
from fabsim.app.cli.options import add_options, inputs_from_args
from fabsim.sim.errors import InputError
from fabsim.sim.files import kind_of
from fabsim.sim.options import default_of, format_value, meta
from fabsim.sim.thermoforming.fit_material import default_cache_dir, EXECUTION, FitInputs, run_fit_material, RUN, SEARCH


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


# the search ranges and grid parse their own way (an argparse error naming the option)
FIT_ARGTYPES = {"sigma0_range_pa": _range, "hardening_range_pa": _range, "youngs_range_mpa": _range}


def add_fit_material_command(sub) -> None:

    f = sub.add_parser(
        "fit-material",
        help="fit the sheet's σ0 and K (and Y) to a measurement by grid search (thesis §4.6)",
        description="Search the yield stress σ0 and hardening K (and Young's modulus Y with --fit-youngs) on a "
                    "log-spaced grid, then a finer grid around the best, against a measurement: a free-inflation "
                    "curve (CSV pressure_pa,apex_height_mm) or printed grid nodes formed over --mold (CSV "
                    "u_mm,v_mm,x_mm,y_mm,z_mm: flat-sheet position in the sheet frame centred at 0, measured 3D "
                    "position in the simulation's mold frame). Writes fit.json, error_surface.png, report.json.")
    f.add_argument("measurement", help=meta(FitInputs, "measurement_path").help)
    add_common(f)
    f.set_defaults(threads=None)
    groups = {title: f.add_argument_group(title) for title in (SEARCH, RUN, EXECUTION)}
    add_options(f, FitInputs, argtypes=FIT_ARGTYPES, groups=groups)
    grid = (default_of(FitInputs, "sigma0_steps"), default_of(FitInputs, "hardening_steps"))
    groups[SEARCH].add_argument("--grid", type=_grid, default=grid,
                                help=f"grid points N or NS,NK over σ0 and K ({format_value(sorted(set(grid)))})")
    f.set_defaults(func=cmd_fit_material)


def fit_inputs_from_args(a: argparse.Namespace, out_dir: Path):
    if a.threads not in (None, 1):
        raise InputError(None, "--threads: fit-material runs one single-threaded simulation per worker; "
                               "use --workers N")
    cache = Path(a.cache_dir).resolve() if a.cache_dir else default_cache_dir(out_dir)
    if cache.exists() and not cache.is_dir():  # found now, not when the first run is stored
        raise InputError(a.cache_dir or str(cache), "the cache folder's name is taken by something else "
                         f"({kind_of(cache.stat().st_mode)}); give a folder")
    return inputs_from_args(FitInputs, a, measurement_path=a.measurement, sigma0_steps=a.grid[0],
                            hardening_steps=a.grid[1], cache_dir=str(cache))


def cmd_fit_material(args) -> int:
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

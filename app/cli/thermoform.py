"""`fabsim thermoform MOLD ...` and `fabsim demo`: the command-line front of
sim/thermoforming/pipeline.py (thesis ch. 4)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, finish, float_or_inf
from fabsim.app.cli.options import add_options, inputs_from_args
from fabsim.resources import model_path
from fabsim.sim.errors import InputError
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import run_thermoform


# where the command line parses a value its own way (its error names the option)
THERMOFORM_ARGTYPES = {"yield_stress_pa": float_or_inf}


def add_thermoform_options(p: argparse.ArgumentParser) -> None:
    """Every ThermoformInputs field with a command-line spelling (sim/thermoforming/inputs.py)."""
    add_options(p, ThermoformInputs, argtypes=THERMOFORM_ARGTYPES)


def thermoform_inputs_from_args(a: argparse.Namespace) -> ThermoformInputs:
    return inputs_from_args(ThermoformInputs, a, mold_path=a.mold)


def cmd_thermoform(args) -> int:
    if args.mold is None and not args.no_mold:
        raise InputError(None, "a MOLD file is needed (or --no-mold for free inflation)")
    inputs = thermoform_inputs_from_args(args)
    out_dir = Path(args.out or "out/thermoform")
    report = run_thermoform(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    auto = report.get("model", {}).get("up_auto")
    if auto and not args.quiet:
        sys.stderr.write(f"fabsim: {auto['text']}\n")
    return finish(report, out_dir, args)


def demo_inputs(threads: int | None = None):
    """The main job on bundled data: the northern hemisphere of a globe (CC0 sphere,
    NASA Blue Marble texture, public domain), 60 mm wide and 30 mm tall."""
    return ThermoformInputs(mold_path=str(model_path("earth", "earth_north_dome.obj")), scale=30.0,
                            threads=threads)


def cmd_demo(args) -> int:
    out_dir = Path(args.out or "out/demo")
    report = run_thermoform(demo_inputs(args.threads), out_dir, progress=ProgressPrinter(args.quiet))
    finish(report, out_dir, args)
    files = ", ".join(report.get("files", []))
    print(f"demo results in {out_dir.resolve()}: report.json, {files}")
    return 0

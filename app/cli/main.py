"""The `fabsim` command line: headless runs of every pipeline.

Each subcommand gathers options into the pipeline's input record and calls the
same function the GUI and the tests call. Bad input: one line on stderr naming
the file and the problem, exit code 2, nothing written. Ctrl-C cancels a run
(exit 130) and leaves nothing behind.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fabsim import __version__
from fabsim.app.cli.common import EXIT_BAD_INPUT, EXIT_CANCELLED, OneLineParser, ProgressPrinter, add_common
from fabsim.app.cli.device import add_device_command
from fabsim.app.cli.droplets import add_droplets_command
from fabsim.app.cli.fit_material import add_fit_material_command
from fabsim.app.cli.hydrograph import add_hydrograph_command
from fabsim.app.cli.thermoform import add_thermoform_options, cmd_demo, cmd_thermoform
from fabsim.app.gui.main import add_gui_arguments, run as run_gui  # Qt-free until `fabsim gui` runs
from fabsim.sim.bench.runner import run_bench
from fabsim.sim.bench.thermoforming import CASES as THERMOFORM_CASES, config_for as thermoform_bench_config
from fabsim.sim.errors import Cancelled, FabsimError
from fabsim.sim.model_io import UP_AXES
from fabsim.sim.outputs import check_output_dir


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="fabsim", description="Surface-mesh physics for computational "
                                "thermoforming, hydrographic printing and water drops (headless).")
    p.add_argument("--version", action="version", version=f"fabsim {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the main job on bundled data (thermoforming a textured globe dome), headless")
    add_common(d)
    d.set_defaults(func=cmd_demo)
    t = sub.add_parser("thermoform", help="simulate vacuum forming and compute the pre-distorted print")
    t.add_argument("mold", nargs="?", help="mold mesh: OBJ, PLY, STL, OFF or GLB")
    add_common(t)
    add_thermoform_options(t)
    t.set_defaults(func=cmd_thermoform)
    b = sub.add_parser("bench", help="error against run time tables")
    add_common(b)
    b.add_argument("--quick", action="store_true", help="a reduced sweep (a few minutes)")
    b.add_argument("--pipeline", action="append",
                   choices=("thermoform", "droplets", "hydrographics", "multi_immersion", "big_scans"),
                   help="benchmark only this pipeline (repeatable; default: every pipeline)")
    b.add_argument("--case", action="append", choices=THERMOFORM_CASES,
                   help="thermoform only: run only this case (repeatable), e.g. real_molds")
    b.set_defaults(func=cmd_bench)
    add_hydrograph_command(sub)
    add_droplets_command(sub)
    add_fit_material_command(sub)
    add_gui_arguments(gui := sub.add_parser("gui", help="the desktop application; --screenshot FILE renders it"))
    gui.set_defaults(func=run_gui)
    add_device_command(sub)
    return p


def cmd_bench(args) -> int:
    out_dir = Path(args.out or "out/bench")
    pipelines, configs = args.pipeline, None
    if args.case:  # the thermoforming sweeps named, at the chosen resolution
        pipelines = ["thermoform"]
        configs = {"thermoform": thermoform_bench_config(args.quick, args.case)}
    run_bench(out_dir, quick=args.quick, progress=ProgressPrinter(args.quiet), threads=args.threads,
              pipelines=pipelines, configs=configs)
    if not args.quiet:
        sys.stderr.write(f"fabsim: bench done; results in {out_dir}\n")
    return 0


# options whose value is a comma list that may start with a minus sign ("-1,0,-1;..."),
# which argparse would otherwise take for an option
_SIGNED_LIST_OPTIONS = ("--directions", "--pose", "--offset", "--rotate", "--gravity-dir")
# options with a choice that starts with a minus sign (--up -y)
_SIGNED_CHOICES = {"--up": tuple(a for a in UP_AXES if a.startswith("-"))}


def _join_signed_lists(argv: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _SIGNED_LIST_OPTIONS and i + 1 < len(argv) and argv[i + 1][:1] == "-" and \
                len(argv[i + 1]) > 1 and (argv[i + 1][1].isdigit() or argv[i + 1][1] == "."):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        if i + 1 < len(argv) and argv[i + 1] in _SIGNED_CHOICES.get(a, ()):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_signed_lists(list(sys.argv[1:] if argv is None else argv)))
    try:
        if getattr(args, "out", None):  # a bad --out is found now, not after the simulation
            check_output_dir(args.out)
        return int(args.func(args) or 0)
    except Cancelled as exc:
        sys.stderr.write(f"fabsim: {exc}; nothing was written\n")
        return EXIT_CANCELLED
    except FabsimError as exc:
        sys.stderr.write(f"fabsim: error: {exc.one_line()}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("fabsim: cancelled; nothing was written\n")
        return EXIT_CANCELLED

"""The `fabsim` command line: headless runs of every pipeline.

Each subcommand gathers options into the pipeline's input record and calls the
same function the GUI and the tests call. Bad input: one line on stderr naming
the file and the problem, exit code 2, nothing written. Ctrl-C cancels a run
(exit 130) and leaves nothing behind.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from .errors import Cancelled, FabsimError, InputError

EXIT_BAD_INPUT = 2
EXIT_CANCELLED = 130


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(None, f"{what} must be {n} comma-separated numbers (got '{text}')") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(None, f"{what} must be {n} comma-separated finite numbers (got '{text}')")
    return vals


def _threads(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of threads >= 1, got '{text}'") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of threads >= 1, got '{text}'")
    return n


class OneLineParser(argparse.ArgumentParser):
    """argparse with the house rule for bad options: one line on stderr, exit 2
    (argparse's own error prints the usage block first). Subcommands inherit it."""

    def error(self, message: str):
        cmd = self.prog[len("fabsim "):] if self.prog.startswith("fabsim ") else self.prog
        self.exit(EXIT_BAD_INPUT, f"fabsim: error: {cmd}: {' '.join(message.split())} (see {self.prog} --help)\n")


def _float_or_inf(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text}") from None


class ProgressPrinter:
    """Progress on stderr: one updating line on a terminal, a line per 10 % otherwise."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.t0 = time.perf_counter()

    def __call__(self, fraction: float, message: str) -> None:
        # nothing before the inputs are loaded: a bad input must give exactly
        # one line on stderr, the error
        if self.quiet or fraction <= 0.0:
            return
        pct = int(100 * max(0.0, min(1.0, fraction)))
        elapsed = time.perf_counter() - self.t0
        if self.tty:
            sys.stderr.write(f"\r[{pct:3d} %  {elapsed:6.1f} s] {message[:70]:<70}")
            if fraction >= 1.0:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif pct // 10 != self.last_decile:
            self.last_decile = pct // 10
            sys.stderr.write(f"[{pct:3d} %  {elapsed:6.1f} s] {message}\n")


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=None, help="output folder (default: out/<command>)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print report.json to stdout too")
    p.add_argument("--threads", type=_threads, default=None, help="cap the native threads (default: all cores)")


def add_thermoform_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("mold and texture")
    g.add_argument("--texture", help="texture image (with the mesh's UVs, or projected with --projection)")
    g.add_argument("--projection", choices=["top"], help="colour a mold without UVs by projecting --texture")
    g.add_argument("--units", default="mm", choices=["mm", "cm", "m", "in"], help="units of the mold file")
    g.add_argument("--scale", type=float, default=1.0, help="extra uniform scale of the mold")
    g.add_argument("--rotate", default="0,0,0", help="RX,RY,RZ degrees applied before placement")
    g.add_argument("--offset", default="0,0", help="DX,DY mm from the work-area centre")
    g.add_argument("--no-mold", action="store_true", help="free inflation (bubble test), no mold")
    g = p.add_argument_group("sheet and machine")
    g.add_argument("--sheet-shape", default="square", choices=["square", "circle"],
                   help="clamp outline (circle: --no-mold only)")
    g.add_argument("--sheet-size", type=float, default=None,
                   help="printed sheet side, mm (130); --no-mold: clamp side or circle diameter")
    g.add_argument("--work-area", type=float, default=110.0, help="clamp opening, mm (110)")
    g.add_argument("--thickness", type=float, default=1.0, help="sheet thickness h0, mm (1)")
    g.add_argument("--max-area", type=float, default=2.0, help="max triangle area, mm² (2)")
    g = p.add_argument_group("material (thesis §4.6)")
    g.add_argument("--youngs-modulus", type=float, default=1.0, help="Y at forming temperature, MPa (1)")
    g.add_argument("--poisson", type=float, default=0.5, help="ν (0.5)")
    g.add_argument("--yield-stress", type=_float_or_inf, default=220.0, help="σ0, Pa (220; inf: elastic)")
    g.add_argument("--hardening", type=float, default=1000.0, help="K, Pa (1000)")
    g = p.add_argument_group("contact")
    g.add_argument("--friction", type=float, default=0.8, help="Coulomb μ (0.8)")
    g.add_argument("--contact-stiffness", type=float, default=5e8, help="k_r, N/m³ (5e8)")
    g.add_argument("--sdf-voxel", type=float, default=2.0, help="SDF voxel size, mm (2)")
    g.add_argument("--sdf-interpolation", default="trilinear", choices=["trilinear", "tricubic"],
                   help="SDF interpolation (trilinear: the thesis, default; tricubic: Catmull-Rom, C1)")
    g.add_argument("--bending", action="store_true",
                   help="add the sheet's bending stiffness (the thesis neglects it): keeps a yielded sheet from "
                        "folding at the element scale under pressure; see README")
    g.add_argument("--stick-on-contact", action="store_true",
                   help="rough (FDM) molds: stick at first contact, no sliding")
    g = p.add_argument_group("process schedule")
    g.add_argument("--clamp-start", type=float, default=None, help="clamp height at start, mm (mold top + 5)")
    g.add_argument("--clamp-end", type=float, default=0.0, help="clamp working height above the bed, mm (0)")
    g.add_argument("--load-step", type=float, default=1.0, help="clamp travel per loading step, mm (1)")
    g.add_argument("--pressure", type=float, default=None,
                   help="final pressure difference, Pa (80000; --no-mold: 100)")
    g.add_argument("--pressure-steps", type=int, default=40, help="steps of the pressure ramp (40)")
    g.add_argument("--hold-steps", type=int, default=60, help="max steps at full pressure (60)")
    g = p.add_argument_group("air pockets and vents (thesis §4.4)")
    g.add_argument("--vents", default=None, metavar="FILE.json",
                   help="vent positions to use (format in README); the run forms once with them open")
    g.add_argument("--no-vents", action="store_true",
                   help="form without vents: air trapped in pockets stays and keeps the sheet off")
    g.add_argument("--pocket-threshold", type=float, default=1.0,
                   help="air pockets below this volume are pruned, mm³ (1)")
    g.add_argument("--vent-diameter", type=float, default=1.0, help="vent hole at the surface, mm (1)")
    g.add_argument("--vent-depth", type=float, default=3.0, help="depth of the fine hole along the normal, mm (3)")
    g.add_argument("--vent-channel", type=float, default=3.0, help="vertical channel through the base, mm (3)")
    g = p.add_argument_group("numerics")
    g.add_argument("--all-operators", action="store_true",
                   help="switch on operators this scene does not need (air-pocket tracking on a mold without "
                        "depressions): for benchmarks, the result must not change")
    g.add_argument("--newton-iterations", type=int, default=50, help="Newton iterations per step (50)")
    g.add_argument("--linear-solver", default="cg", choices=["cg", "ldlt", "cg_ic"],
                   help="cg: Jacobi PCG (default, fastest here), ldlt: sparse LDLᵀ, cg_ic: IC-PCG")
    g = p.add_argument_group("print")
    g.add_argument("--dpi", type=int, default=300, help="printer resolution (300)")
    g.add_argument("--icc", default=None, help="printer ICC profile for pattern_cmyk.tif")
    g.add_argument("--mirror", action="store_true", help="mirror the print (decal applied face down)")
    g.add_argument("--max-passes", type=int, default=4, help="cap on repeated print passes (4)")
    g.add_argument("--no-preview", action="store_true", help="skip preview.png")


def thermoform_inputs_from_args(a: argparse.Namespace):
    from .thermoforming_inputs import ThermoformInputs

    return ThermoformInputs(
        mold_path=a.mold, texture_path=a.texture, projection=a.projection, units=a.units, scale=a.scale,
        rotate_deg=_floats(a.rotate, 3, "--rotate"), offset_mm=_floats(a.offset, 2, "--offset"),
        no_mold=a.no_mold, sheet_shape=a.sheet_shape, sheet_size_mm=a.sheet_size, work_area_mm=a.work_area,
        thickness_mm=a.thickness, max_area_mm2=a.max_area, youngs_modulus_mpa=a.youngs_modulus,
        poisson=a.poisson, yield_stress_pa=a.yield_stress, hardening_pa=a.hardening, friction=a.friction,
        contact_stiffness_n_m3=a.contact_stiffness, sdf_voxel_mm=a.sdf_voxel,
        sdf_interpolation=a.sdf_interpolation, stick_on_contact=a.stick_on_contact, bending=a.bending,
        clamp_start_mm=a.clamp_start, clamp_end_mm=a.clamp_end, load_step_mm=a.load_step,
        pressure_pa=a.pressure, pressure_steps=a.pressure_steps, hold_steps=a.hold_steps,
        newton_max_iterations=a.newton_iterations, linear_solver=a.linear_solver, dpi=a.dpi, icc_path=a.icc,
        mirror=a.mirror, max_print_passes=a.max_passes, preview=not a.no_preview, threads=a.threads,
        vents_path=a.vents, no_vents=a.no_vents, pocket_threshold_mm3=a.pocket_threshold,
        vent_surface_diameter_mm=a.vent_diameter, vent_surface_depth_mm=a.vent_depth,
        vent_channel_diameter_mm=a.vent_channel, all_operators=a.all_operators)


def _finish(report: dict, out_dir: Path, args) -> int:
    if args.json:
        print(json.dumps(report, indent=2))
    if not args.quiet:
        t = report["timings_s"]["total"]
        sys.stderr.write(f"fabsim: {report['pipeline']} done in {t:.1f} s; results in {out_dir}\n")
        for w in report.get("warnings", []):
            sys.stderr.write(f"fabsim: warning: {w}\n")
    return 0


def cmd_thermoform(args) -> int:
    from .thermoforming import run_thermoform

    if args.mold is None and not args.no_mold:
        raise InputError(None, "a MOLD file is needed (or --no-mold for free inflation)")
    inputs = thermoform_inputs_from_args(args)
    out_dir = Path(args.out or "out/thermoform")
    report = run_thermoform(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    return _finish(report, out_dir, args)


def demo_inputs(threads: int | None = None):
    """The main job on bundled data: the northern hemisphere of a globe (CC0 sphere,
    NASA Blue Marble texture, public domain), 60 mm wide and 30 mm tall."""
    from fabsim.resources import model_path

    from .thermoforming_inputs import ThermoformInputs

    return ThermoformInputs(mold_path=str(model_path("earth", "earth_north_dome.obj")), scale=30.0,
                            threads=threads)


def cmd_demo(args) -> int:
    from .thermoforming import run_thermoform

    out_dir = Path(args.out or "out/demo")
    report = run_thermoform(demo_inputs(args.threads), out_dir, progress=ProgressPrinter(args.quiet))
    _finish(report, out_dir, args)
    files = ", ".join(report.get("files", []))
    print(f"demo results in {out_dir.resolve()}: report.json, {files}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from fabsim import __version__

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
                   choices=("thermoform", "droplets", "hydrographics", "multi_immersion"),
                   help="benchmark only this pipeline (repeatable; default: every pipeline)")
    b.set_defaults(func=cmd_bench)
    from .hydro_cli import add_hydrograph_command

    add_hydrograph_command(sub)
    from .droplets_cli import add_droplets_command

    add_droplets_command(sub)
    from .fit_cli import add_fit_material_command

    add_fit_material_command(sub)
    from fabsim.app.main import add_gui_arguments, run as run_gui  # no Qt imported until `fabsim gui` runs

    add_gui_arguments(gui := sub.add_parser("gui", help="the desktop application; --screenshot FILE renders it"))
    gui.set_defaults(func=run_gui)
    from .device_cli import add_device_command

    add_device_command(sub)
    return p


def cmd_bench(args) -> int:
    from .bench import run_bench

    out_dir = Path(args.out or "out/bench")
    run_bench(out_dir, quick=args.quick, progress=ProgressPrinter(args.quiet), threads=args.threads,
              pipelines=args.pipeline)
    if not args.quiet:
        sys.stderr.write(f"fabsim: bench done; results in {out_dir}\n")
    return 0


# options whose value is a comma list that may start with a minus sign ("-1,0,-1;..."),
# which argparse would otherwise take for an option
_SIGNED_LIST_OPTIONS = ("--directions", "--pose", "--offset", "--rotate", "--gravity-dir")


def _join_signed_lists(argv: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _SIGNED_LIST_OPTIONS and i + 1 < len(argv) and argv[i + 1][:1] == "-" and \
                len(argv[i + 1]) > 1 and (argv[i + 1][1].isdigit() or argv[i + 1][1] == "."):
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
            from .outputs import check_output_dir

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

"""`fabsim thermoform MOLD ...` and `fabsim demo`: the command-line front of
sim/thermoforming/pipeline.py (thesis ch. 4)."""
from __future__ import annotations

import argparse
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish, float_or_inf, floats
from fabsim.resources import model_path
from fabsim.sim.errors import InputError
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import run_thermoform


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
    g.add_argument("--yield-stress", type=float_or_inf, default=220.0, help="σ0, Pa (220; inf: elastic)")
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
    return ThermoformInputs(
        mold_path=a.mold, texture_path=a.texture, projection=a.projection, units=a.units, scale=a.scale,
        rotate_deg=floats(a.rotate, 3, "--rotate"), offset_mm=floats(a.offset, 2, "--offset"),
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


def cmd_thermoform(args) -> int:
    if args.mold is None and not args.no_mold:
        raise InputError(None, "a MOLD file is needed (or --no-mold for free inflation)")
    inputs = thermoform_inputs_from_args(args)
    out_dir = Path(args.out or "out/thermoform")
    report = run_thermoform(inputs, out_dir, progress=ProgressPrinter(args.quiet))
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

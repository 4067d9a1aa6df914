"""Inputs of the thermoforming pipeline, with the thesis' defaults in one place.

Units are in the field names; each field's unit, valid range, help text and
command-line spelling are in its metadata (sim/options.py), which the CLI and
the GUI forms are built from. Defaults: thesis §4.3 and §4.6 (SPEC.md §C):
13 cm sheet, 11 cm work area, 1 mm PE, max triangle area 2 mm², Y = 1 MPa,
ν = 0.5, σ0 = 220 Pa, K = 1000 Pa, μ = 0.8, k_r = 5·10⁸ N/m³, 2 mm SDF voxels,
300 DPI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from fabsim.sim import resource_guard
from fabsim.sim.errors import InputError
from fabsim.sim.model_io import FIT_HELP, SIMPLIFY_HELP, UNIT_SCALE_MM, UP_AXES, UP_DEFAULT_TEXT, UP_HELP
from fabsim.sim.options import (NON_NEGATIVE, POSITIVE, POSITIVE_OR_INF, at_least, base_cut_option, between,
                               comma_floats, format_value, meta, option)


# defaults resolved from other inputs (the None defaults below)
PRINTED_SHEET_MM = 130.0          # printed sheet side over a mold (thesis §4.3: 13 cm)
FORMING_PRESSURE_PA = 80_000.0    # final pressure difference over a mold
FREE_INFLATION_PRESSURE_PA = 100.0
CLAMP_START_ABOVE_MOLD_MM = 5.0   # the clamp starts this far above the mold top

# resource estimates (sim/resource_guard.py), measured peaks of small runs with margin:
# Triangle's q30 mesh averages about half the area bound per triangle
TRIANGLE_AREA_FILL = 0.5
SHEET_BYTES_PER_TRIANGLE = 4000     # FEM state, Hessian and its factor, contact, air pockets
SDF_BYTES_PER_VOXEL = 16            # the grid and its copy
PATTERN_BYTES_PER_PIXEL = 500       # the pattern's float64 per-pixel arrays (landing, colour, passes)

# --up auto: the up axis with the least undercut (pipeline.choose_up)
UP_AUTO = "auto"

MOLD = "mold and texture"
SHEET = "sheet and machine"
MATERIAL = "material (thesis §4.6)"
CONTACT = "contact"
SCHEDULE = "process schedule"
VENTS = "air pockets and vents (thesis §4.4)"
NUMERICS = "numerics"
PRINT = "print"


@dataclass
class ThermoformInputs:
    # what is formed
    mold_path: str | None = option(None, help="mold mesh: OBJ, PLY, STL, OFF or GLB", group=MOLD)
    texture_path: str | None = option(
        None, help="texture image (with the mesh's UVs, or projected with --projection)", cli="--texture", group=MOLD)
    projection: str | None = option(None, choices=("top",), help="colour a mold without UVs by projecting --texture",
                                    cli="--projection", group=MOLD)
    units: str = option("mm", choices=tuple(UNIT_SCALE_MM), help="units of the mold file", cli="--units", group=MOLD)
    scale: float = option(1.0, range=POSITIVE, help="extra uniform scale of the mold", cli="--scale", group=MOLD)
    up: str | None = option(
        None, choices=(*UP_AXES, UP_AUTO), default_text=UP_DEFAULT_TEXT, cli="--up", group=MOLD,
        help=UP_HELP + "; auto: of the six, the one with the least undercut area (default {default})")
    base_cut: str = base_cut_option(MOLD)
    rotate_deg: tuple[float, float, float] = option(
        (0.0, 0.0, 0.0), unit="°", help="RX,RY,RZ degrees applied after --up, before placement ({default})",
        cli="--rotate",
        metavar="ROTATE", parse=comma_floats(3, "--rotate"), group=MOLD)
    offset_mm: tuple[float, float] = option(
        (0.0, 0.0), unit="mm", help="DX,DY mm from the work-area centre ({default})", cli="--offset",
        metavar="OFFSET", parse=comma_floats(2, "--offset"), group=MOLD)
    simplify: bool = option(True, help=SIMPLIFY_HELP, cli="--no-simplify", group=MOLD)
    fit: bool = option(False, help=FIT_HELP, cli="--fit", group=MOLD)
    no_mold: bool = option(False, help="free inflation (bubble test), no mold", cli="--no-mold", group=MOLD)
    # sheet and machine
    sheet_shape: str = option("square", choices=("square", "circle"), help="clamp outline (circle: --no-mold only)",
                              cli="--sheet-shape", group=SHEET)
    sheet_size_mm: float | None = option(
        None, unit="mm", range=POSITIVE, default_text=f"{PRINTED_SHEET_MM:g}",
        help="printed sheet side, mm ({default}); --no-mold: clamp side or circle diameter", cli="--sheet-size",
        group=SHEET)
    work_area_mm: float = option(110.0, unit="mm", range=POSITIVE, help="clamp opening", cli="--work-area",
                                 group=SHEET)
    thickness_mm: float = option(1.0, unit="mm", range=POSITIVE, help="sheet thickness h0", cli="--thickness",
                                 group=SHEET)
    max_area_mm2: float = option(2.0, unit="mm²", range=POSITIVE, help="max triangle area", cli="--max-area",
                                 group=SHEET)
    min_angle_deg: float = option(30.0, unit="°", help="min triangle angle of the sheet mesh (Triangle)", group=SHEET)
    # material (§4.6)
    youngs_modulus_mpa: float = option(1.0, unit="MPa", range=POSITIVE, help="Y at forming temperature",
                                       cli="--youngs-modulus", group=MATERIAL)
    poisson: float = option(0.5, range=between(0, 0.5), help="ν", cli="--poisson", group=MATERIAL)
    yield_stress_pa: float = option(220.0, unit="Pa", range=POSITIVE_OR_INF, help="σ0, Pa ({default}; inf: elastic)",
                                    cli="--yield-stress", group=MATERIAL)
    hardening_pa: float = option(1000.0, unit="Pa", range=NON_NEGATIVE, help="K", cli="--hardening", group=MATERIAL)
    # contact (§4.3.1.3)
    friction: float = option(0.8, range=NON_NEGATIVE, help="Coulomb μ", cli="--friction", group=CONTACT)
    contact_stiffness_n_m3: float = option(5e8, unit="N/m³", range=POSITIVE, help="k_r", cli="--contact-stiffness",
                                           group=CONTACT)
    sdf_voxel_mm: float = option(2.0, unit="mm", range=POSITIVE, help="SDF voxel size", cli="--sdf-voxel",
                                 group=CONTACT)
    # tricubic by default: the thesis' trilinear field has a contact force that
    # jumps across voxel faces, and Newton stalled where a vertex came to rest on
    # such a crease (Bob's and Spot's vacuum steps, README "Converged or honest")
    sdf_interpolation: str = option(
        "tricubic", choices=("trilinear", "tricubic"),
        help="SDF interpolation (tricubic: Catmull-Rom, C1, the contact force continuous; trilinear: the "
             "thesis, its force jumps across voxel faces) ({default})",
        cli="--sdf-interpolation", group=CONTACT)
    stick_on_contact: bool = option(False, help="rough (FDM) molds: stick at first contact, no sliding",
                                    cli="--stick-on-contact", group=CONTACT)
    self_contact: bool = option(
        True, help="leave out the sheet's self-contact (on with a mold: keeps folds from passing through "
                   "themselves; not in the thesis, §4.7)", cli="--no-self-contact", group=CONTACT)
    bending: bool = option(
        False, help="add the sheet's bending stiffness (the thesis neglects it, Fig 4.5): keeps a yielded sheet from "
                    "folding at the element scale under pressure; see README", cli="--bending", group=CONTACT)
    # process schedule (§4.3.2)
    clamp_start_mm: float | None = option(
        None, unit="mm", default_text=f"mold top + {CLAMP_START_ABOVE_MOLD_MM:g}", help="clamp height at start",
        cli="--clamp-start", group=SCHEDULE)
    clamp_end_mm: float = option(0.0, unit="mm", range=NON_NEGATIVE, help="clamp working height above the bed",
                                 cli="--clamp-end", group=SCHEDULE)
    load_step_mm: float = option(1.0, unit="mm", range=POSITIVE, help="clamp travel per loading step",
                                 cli="--load-step", group=SCHEDULE)
    pressure_pa: float | None = option(
        None, unit="Pa", range=NON_NEGATIVE,
        default_text=f"{FORMING_PRESSURE_PA:g}; --no-mold: {FREE_INFLATION_PRESSURE_PA:g}",
        help="final pressure difference", cli="--pressure", group=SCHEDULE)
    pressure_steps: int = option(40, range=at_least(1), help="steps of the pressure ramp", cli="--pressure-steps",
                                 group=SCHEDULE)
    hold_steps: int = option(60, range=at_least(0), help="max steps at full pressure (extra steps until the sheet "
                             "settles)", cli="--hold-steps", group=SCHEDULE)
    # air pockets and vents (§4.4)
    vents_path: str | None = option(
        None, help="vent positions to use (format in README); the run forms once with them open", cli="--vents",
        metavar="FILE.json", group=VENTS)
    no_vents: bool = option(False, help="form without vents: air trapped in pockets stays and keeps the sheet off",
                            cli="--no-vents", group=VENTS)
    pocket_threshold_mm3: float = option(1.0, unit="mm³", range=NON_NEGATIVE,
                                         help="air pockets below this volume are pruned", cli="--pocket-threshold",
                                         group=VENTS)
    # Fig 4.11: a fine hole along the surface normal down to a depth, then a vertical channel through the base
    vent_surface_diameter_mm: float = option(1.0, unit="mm", range=POSITIVE, help="vent hole at the surface",
                                             cli="--vent-diameter", group=VENTS)
    vent_surface_depth_mm: float = option(3.0, unit="mm", range=POSITIVE,
                                          help="depth of the fine hole along the normal", cli="--vent-depth",
                                          group=VENTS)
    vent_channel_diameter_mm: float = option(3.0, unit="mm", range=POSITIVE,
                                             help="vertical channel through the base", cli="--vent-channel",
                                             group=VENTS)
    all_operators: bool = option(
        False, help="switch on operators this scene does not need (air-pocket tracking on a mold without "
                    "depressions): for benchmarks, the result must not change", cli="--all-operators", group=NUMERICS)
    # numerics
    newton_max_iterations: int = option(50, range=at_least(1), help="Newton iterations per step",
                                        cli="--newton-iterations", group=NUMERICS)
    newton_rtol: float = option(1e-6, help="Newton's relative residual tolerance", group=NUMERICS)
    linear_solver: str = option("cg", choices=("cg", "ldlt", "cg_ic"),
                                help="cg: Jacobi PCG (fastest here), ldlt: sparse LDLᵀ, cg_ic: IC-PCG ({default})",
                                cli="--linear-solver", group=NUMERICS)
    max_substep_depth: int = option(4, range=at_least(0), help="a failed step is halved up to this many times",
                                    group=NUMERICS)
    # output
    dpi: int = option(300, range=between(10, 2400), help="printer resolution", cli="--dpi", group=PRINT)
    icc_path: str | None = option(None, help="printer ICC profile for pattern_cmyk.tif", cli="--icc", group=PRINT)
    mirror: bool = option(False, help="mirror the print (decal applied face down)", cli="--mirror", group=PRINT)
    max_print_passes: int = option(4, range=between(1, 16),
                                   help="cap on repeated print passes (where the stretch thins the ink)",
                                   cli="--max-passes", group=PRINT)
    preview: bool = option(True, help="skip preview.png", cli="--no-preview", group=PRINT)
    threads: int | None = option(None, default_text="all cores", help="cap the native threads (>= 1)")

    def resolved_sheet_size_mm(self) -> float:
        if self.sheet_size_mm is not None:
            return float(self.sheet_size_mm)
        return self.work_area_mm if self.no_mold else PRINTED_SHEET_MM

    def resolved_bending(self) -> bool:
        return bool(self.bending)

    def resolved_pressure_pa(self) -> float:
        if self.pressure_pa is not None:
            return float(self.pressure_pa)
        return FREE_INFLATION_PRESSURE_PA if self.no_mold else FORMING_PRESSURE_PA

    def validate(self) -> None:
        """Option values that make no physical sense: one InputError naming the option."""
        def positive(name: str, value: float, allow_inf: bool = False) -> None:
            ok = value is not None and (value > 0) and (allow_inf or math.isfinite(value))
            if not ok:
                raise InputError(None, f"{meta(ThermoformInputs, name).cli} must be a positive number (got {value})")

        if not self.no_mold and not self.mold_path:
            raise InputError(None, "a MOLD file is needed (or --no-mold for free inflation)")
        if self.sheet_shape not in ("square", "circle"):
            raise InputError(None, f"--sheet-shape must be square or circle (got {self.sheet_shape})")
        if self.sheet_shape == "circle" and not self.no_mold:
            raise InputError(None, "--sheet-shape circle is for --no-mold free inflation; the former clamps a square")
        for name in ("work_area_mm", "thickness_mm", "max_area_mm2", "youngs_modulus_mpa",
                     "sdf_voxel_mm", "load_step_mm", "contact_stiffness_n_m3", "scale"):
            positive(name, getattr(self, name))
        positive("yield_stress_pa", self.yield_stress_pa, allow_inf=True)
        if self.sheet_size_mm is not None:
            positive("sheet_size_mm", self.sheet_size_mm)
            if not self.no_mold and self.sheet_size_mm < self.work_area_mm:
                raise InputError(None, f"--sheet-size {self.sheet_size_mm} mm is smaller than the work area "
                                       f"{self.work_area_mm} mm")
        if not (0.0 <= self.poisson < 0.5 + 1e-12):
            raise InputError(None, f"--poisson must be in [0, 0.5] (got {self.poisson})")
        if not (self.hardening_pa >= 0 and math.isfinite(self.hardening_pa)):
            raise InputError(None, f"--hardening must be >= 0 (got {self.hardening_pa})")
        if not (self.friction >= 0 and math.isfinite(self.friction)):
            raise InputError(None, f"--friction must be >= 0 (got {self.friction})")
        p = self.resolved_pressure_pa()
        if not (p >= 0 and math.isfinite(p)):
            raise InputError(None, f"--pressure must be >= 0 Pa (got {p})")
        if self.pressure_steps < 1 or self.hold_steps < 0 or self.newton_max_iterations < 1:
            raise InputError(None, "--pressure-steps and --newton-iterations must be >= 1, --hold-steps >= 0")
        for name, value in (("--clamp-start", self.clamp_start_mm), ("--clamp-end", self.clamp_end_mm)):
            if value is not None and not math.isfinite(value):
                raise InputError(None, f"{name} must be a finite height in mm (got {value})")
        # the clamp descends from its start onto the mold down to its working
        # height (§4.3.2); the mold stands on the bed (z = 0), which the clamp
        # frame cannot pass. (The mold top is checked once the mold is loaded.)
        if self.clamp_end_mm < 0:
            raise InputError(None, f"--clamp-end {self.clamp_end_mm:g} mm is below the bed: it is the clamp's "
                                   "working height above the bed (>= 0 mm)")
        if self.clamp_start_mm is not None and self.clamp_start_mm < self.clamp_end_mm:
            raise InputError(None, f"--clamp-start {self.clamp_start_mm:g} mm is below --clamp-end "
                                   f"{self.clamp_end_mm:g} mm: the clamp descends from its start to its working height")
        if self.linear_solver not in ("ldlt", "cg", "cg_ic"):
            raise InputError(None, f"--linear-solver must be ldlt, cg or cg_ic (got {self.linear_solver})")
        if not (10 <= self.dpi <= 2400):
            raise InputError(None, f"--dpi must be between 10 and 2400 (got {self.dpi})")
        if self.sdf_interpolation not in ("trilinear", "tricubic"):
            raise InputError(None, f"--sdf-interpolation must be trilinear or tricubic (got {self.sdf_interpolation})")
        if self.no_mold and (self.vents_path is not None or self.no_vents):
            raise InputError(self.vents_path, "--vents and --no-vents need a mold (free inflation traps no air)")
        if self.vents_path is not None and self.no_vents:
            raise InputError(None, "--vents and --no-vents exclude each other")
        if not (self.pocket_threshold_mm3 >= 0 and math.isfinite(self.pocket_threshold_mm3)):
            raise InputError(None, f"--pocket-threshold must be a finite volume >= 0 mm³ (got {self.pocket_threshold_mm3})")
        for name, value in (("--vent-diameter", self.vent_surface_diameter_mm), ("--vent-depth", self.vent_surface_depth_mm),
                            ("--vent-channel", self.vent_channel_diameter_mm)):
            if not (value > 0 and math.isfinite(value)):
                raise InputError(None, f"{name} must be a positive number of mm (got {value})")
        if not (self.vent_surface_diameter_mm <= self.vent_channel_diameter_mm):
            raise InputError(None, f"vent sizes: --vent-diameter {self.vent_surface_diameter_mm:g} mm must not exceed "
                                   f"--vent-channel {self.vent_channel_diameter_mm:g} mm")
        if not (1 <= self.max_print_passes <= 16):
            raise InputError(None, f"--max-passes must be between 1 and 16 (got {self.max_print_passes})")
        if self.max_substep_depth < 0:
            raise InputError(None, f"max_substep_depth must be >= 0 (got {self.max_substep_depth})")
        # (the mold's own colours are known once it is loaded: the pipeline checks again then)
        resource_guard.check(self.resource_needs(coloured=self.texture_path is not None))

    def resource_needs(self, mold_top_mm: float | None = None, coloured: bool = True) -> list:
        """The run's largest arrays (resource_guard.Need): the sheet mesh, the mold's SDF
        grid and the pattern's pixels. Before the mold is loaded (mold_top_mm None) the
        SDF counts only the clamp's travel it knows of; `coloured` False: no pattern."""
        mm = format_value
        side = self.work_area_mm if not self.no_mold else self.resolved_sheet_size_mm()
        area = side * side * (math.pi / 4 if self.no_mold and self.sheet_shape == "circle" else 1.0)
        where = f"--work-area {mm(side)} mm" if not self.no_mold else f"--sheet-size {mm(side)} mm"
        needs = [resource_guard.Need(f"the sheet mesh (--max-area {mm(self.max_area_mm2)} mm² over {where})",
                                     area / (TRIANGLE_AREA_FILL * self.max_area_mm2), "triangles",
                                     SHEET_BYTES_PER_TRIANGLE)]
        if self.no_mold:
            return needs
        # the grid spans the clamp's travel and the sheet's thickness either side (pipeline._mold_distance)
        top = max(mold_top_mm or 0.0, self.clamp_start_mm or 0.0)
        height = top + CLAMP_START_ABOVE_MOLD_MM * (self.clamp_start_mm is None) + 2 * self.thickness_mm
        h = self.sdf_voxel_mm
        voxels = (side / h + 5) ** 2 * (height / h + 5)  # (+5: the grid's margins and end points)
        known = "" if mold_top_mm is not None else "at least "
        needs.append(resource_guard.Need(
            f"the mold's distance field (--sdf-voxel {mm(h)} mm over --work-area {mm(side)} mm and {known}"
            f"{mm(height)} mm of height with --thickness {mm(self.thickness_mm)} mm)", voxels, "voxels",
            SDF_BYTES_PER_VOXEL))
        if coloured:
            sheet = self.resolved_sheet_size_mm()
            needs.append(resource_guard.Need(f"the pattern (--dpi {self.dpi} over --sheet-size {mm(sheet)} mm)",
                                             (sheet / 25.4 * self.dpi) ** 2, "pixels", PATTERN_BYTES_PER_PIXEL))
        return needs

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["sheet_size_mm"] = self.resolved_sheet_size_mm()
        d["pressure_pa"] = self.resolved_pressure_pa()
        d["bending"] = self.resolved_bending()
        return d

"""Inputs of the thermoforming pipeline, with the thesis' defaults in one place.

Units are in the field names. Defaults: thesis §4.3 and §4.6 (SPEC.md §C):
13 cm sheet, 11 cm work area, 1 mm PE, max triangle area 2 mm², Y = 1 MPa,
ν = 0.5, σ0 = 220 Pa, K = 1000 Pa, μ = 0.8, k_r = 5·10⁸ N/m³, 2 mm SDF voxels,
300 DPI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from fabsim.sim.errors import InputError


@dataclass
class ThermoformInputs:
    # what is formed
    mold_path: str | None = None
    texture_path: str | None = None
    projection: str | None = None          # colour a mold without UVs: 'top' planar projection
    units: str = "mm"                      # mm | cm | m | in
    scale: float = 1.0                     # extra uniform scale of the mold
    rotate_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_mm: tuple[float, float] = (0.0, 0.0)
    no_mold: bool = False                  # free inflation (bubble test)
    # sheet and machine
    sheet_shape: str = "square"            # square | circle (circle only for --no-mold)
    sheet_size_mm: float | None = None     # printed sheet side (130); for --no-mold: clamp side/diameter
    work_area_mm: float = 110.0            # clamp opening, the simulated free sheet
    thickness_mm: float = 1.0              # h0
    max_area_mm2: float = 2.0
    min_angle_deg: float = 30.0
    # material (§4.6)
    youngs_modulus_mpa: float = 1.0
    poisson: float = 0.5
    yield_stress_pa: float = 220.0         # σ0; inf switches plasticity off
    hardening_pa: float = 1000.0           # K
    # contact (§4.3.1.3)
    friction: float = 0.8                  # μ
    contact_stiffness_n_m3: float = 5e8    # k_r
    sdf_voxel_mm: float = 2.0
    sdf_interpolation: str = "trilinear"   # trilinear (the thesis) | tricubic (Catmull-Rom, C1)
    stick_on_contact: bool = False         # rough (FDM) molds: stick at first contact, no sliding
    bending: bool = False                  # the sheet's bending stiffness (the thesis neglects it, Fig 4.5)
    # process schedule (§4.3.2)
    clamp_start_mm: float | None = None    # clamp height at the start (default: mold top + 5 mm)
    clamp_end_mm: float = 0.0              # working position, height above the bed
    load_step_mm: float = 1.0              # clamp travel per loading step
    pressure_pa: float | None = None       # final pressure difference (default 80 kPa; 100 Pa free inflation)
    pressure_steps: int = 40
    hold_steps: int = 60                   # extra steps at full pressure until the sheet settles
    # air pockets and vents (§4.4)
    vents_path: str | None = None          # user-edited vents (JSON, sim/thermoforming/vents.py); single pass with them open
    no_vents: bool = False                 # form without vents: trapped air stays (what an unvented mold gives)
    pocket_threshold_mm3: float = 1.0      # pockets below this are pruned into their parent
    vent_surface_diameter_mm: float = 1.0  # Fig 4.11: fine hole along the surface normal ...
    vent_surface_depth_mm: float = 3.0     # ... down to this depth
    vent_channel_diameter_mm: float = 3.0  # then a vertical channel down through the base
    all_operators: bool = False            # switch on operators the scene does not need (benchmarks)
    # numerics
    newton_max_iterations: int = 50
    newton_rtol: float = 1e-6
    linear_solver: str = "cg"              # cg (Jacobi PCG, fastest here) | ldlt | cg_ic
    max_substep_depth: int = 4             # a failed step is halved up to this many times
    # output
    dpi: int = 300
    icc_path: str | None = None
    mirror: bool = False                   # mirror the print (decal applied face down)
    max_print_passes: int = 4              # cap on repeated prints where the stretch thins the ink
    preview: bool = True
    threads: int | None = None

    def resolved_sheet_size_mm(self) -> float:
        if self.sheet_size_mm is not None:
            return float(self.sheet_size_mm)
        return self.work_area_mm if self.no_mold else 130.0

    def resolved_bending(self) -> bool:
        return bool(self.bending)

    def resolved_pressure_pa(self) -> float:
        if self.pressure_pa is not None:
            return float(self.pressure_pa)
        return 100.0 if self.no_mold else 80_000.0

    def validate(self) -> None:
        """Option values that make no physical sense: one InputError naming the option."""
        def positive(name: str, value: float, allow_inf: bool = False) -> None:
            ok = value is not None and (value > 0) and (allow_inf or math.isfinite(value))
            if not ok:
                raise InputError(None, f"--{name.replace('_', '-')} must be a positive number (got {value})")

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
            raise InputError(None, "--max-substep-depth must be >= 0")

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["sheet_size_mm"] = self.resolved_sheet_size_mm()
        d["pressure_pa"] = self.resolved_pressure_pa()
        d["bending"] = self.resolved_bending()
        return d

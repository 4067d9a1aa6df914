"""Inputs of the hydrographic printing pipelines (thesis ch. 3): one immersion
(HydrographInputs, sim/hydrographics/pipeline.py) and several
(MultiImmersionInputs, sim/hydrographics/multi_immersion.py), with their parse
helpers (film size, pose file, dipping directions).

Units are in the field names; each field's unit, valid range, help text and
command-line spelling are in its metadata (sim/options.py), which the CLI and
the GUI forms are built from. Defaults: the thesis' §3.6.

Frames: the film frame has its origin at the film centre, x along the film's
width, y along its height, z up, the water at z = 0. The pose places the model:
rotation RX,RY,RZ (degrees, about x then y then z, fixed axes) about the
model's bounding-box centre, then its footprint centre at (TX, TY) and its
lowest point TZ >= 0 above the water. A dipping direction (model frame) is the
way the object travels into the water; the mount holds the model from its +z
side, so dz < 0.
"""
from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fabsim.sim import model_io, resource_guard
from fabsim.sim.model_io import FIT_HELP, SIMPLIFY_HELP, UNIT_SCALE_MM, UP_AXES, UP_DEFAULT_TEXT, UP_HELP
from fabsim.sim.errors import InputError
from fabsim.sim.files import read_input_text
from fabsim.sim.hydrographics.film import FilmFrame
from fabsim.sim.hydrographics.region_labelling import MIN_REGION_AREA_MM2, SEAM_COST_MM
from fabsim.sim.hydrographics.seam_weights import SEAM_WIDTH_MM
from fabsim.sim.options import at_least, POSITIVE, base_cut_option, between, comma_floats, format_value, option

FILM_SIZES_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0)}
# the thesis' limit of the Stokes model (§3.3.5.2): local stretch rate σ1 - 1
STOKES_STRETCH_LIMIT = 0.3
FILM_MODELS = ("stokes", "viscous", "auto")
PIXEL_MAPS = ("lattice", "particles")
# resource estimates (sim/resource_guard.py), measured peaks of small runs with margin
PATTERN_BYTES_PER_PIXEL = 200       # per-pixel landing state, colour and stretch maps
PARTICLE_BYTES = 200                # a tracked particle's position, face, stretch and their step copies
FILM_BYTES_PER_TRIANGLE = 2000      # the film mesh, its FEM system and the per-step remesh
CONTOUR_TRIANGLES_PER_VERTEX = 6    # Triangle's grading from the fine Γs out to --max-area
# d_z must be below -this after normalisation (d_z = 0 is a sideways dip: the clamp side would go in level
# with the first part)
UP_TOLERANCE = 1e-9
# two directions closer than this are the same dip
SAME_DIRECTION_DEG = 1.0
# HydrographInputs fields a multi-immersion run sets itself
MULTI_IMMERSION_OWN_FIELDS = ("model_path", "texture_path", "units", "scale", "up", "pose", "pose_file", "threads",
                              "preview", "simplify")

POSE = "model and pose"
FILM = "film and dipping (thesis §3.3, §3.6)"
NUMERICS = "numerics"
PRINT = "print"
MULTI = "multi-immersion (thesis §3.5)"
HYDROGRAPH_GROUPS = (POSE, FILM, NUMERICS, PRINT, MULTI)


@dataclass
class HydrographInputs:
    """Everything one single-immersion run needs (defaults: the thesis' §3.6)."""

    model_path: str = option(help="textured model: OBJ, PLY, STL, OFF or GLB (closed surface)", group=POSE)
    texture_path: str | None = option(None, help="texture image (with the model's UVs)", cli="--texture", group=POSE)
    units: str = option("mm", choices=tuple(UNIT_SCALE_MM), help="units of the model file", cli="--units", group=POSE)
    scale: float = option(1.0, range=POSITIVE, help="extra uniform scale of the model", cli="--scale", group=POSE)
    up: str | None = option(None, choices=tuple(UP_AXES), default_text=UP_DEFAULT_TEXT, cli="--up", group=POSE,
                            help=UP_HELP + "; with --directions, their frame (default {default})")
    base_cut: str = base_cut_option(POSE)
    simplify: bool = option(True, help=SIMPLIFY_HELP, cli="--no-simplify", group=POSE)
    fit: bool = option(False, help=FIT_HELP, cli="--fit", group=POSE)
    pose: tuple = option(
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), unit="°, mm", parse=comma_floats(6, "--pose"), cli="--pose",
        help="after --up, RX,RY,RZ,TX,TY,TZ: degrees about the model's bounding-box centre (x, then y, then z), then footprint "
             "centre at TX,TY mm from the film centre and lowest point TZ mm above the water (default {default}); "
             "the older spelling of --rotate RX,RY,RZ --offset TX,TY,TZ", group=POSE)
    pose_file: str | None = option(
        None, cli="--pose-file", group=POSE,
        help="calibration JSON instead of --pose: {\"matrix\": 4x4 rigid transform model->film (mm)} as measured by "
             "the depth camera/ICP (§3.4), or {\"rotation_deg\": [..], \"translation_mm\": [..]}")
    film_size_mm: tuple = option(FILM_SIZES_MM["a4"], unit="mm", parse=lambda t: parse_film_size(t), cli="--film-size",
                                 cli_default="a4", help="a4 (210x297), a3, or WxH in mm ({default})", group=FILM)
    film_frame: str = option("rect", help="rect (taped film edge) or circle:RADIUS mm", cli="--film-frame",
                             group=FILM)
    dip_speed_mm_s: float = option(5.0, unit="mm/s", range=between(0, 50, lo_open=True), help="v_d",
                                   cli="--dip-speed", group=FILM)
    travel_mm: float = option(400.0, unit="mm", range=POSITIVE, help="the vertical motor's stroke", cli="--travel",
                              group=POSE)
    # auto by default: every bundled model at 60 mm stretches Stokes far past its limit, a plain run
    # should not hand back a map the thesis does not trust
    film_model: str = option(
        "auto", choices=FILM_MODELS, cli="--film-model", group=FILM,
        help="stokes (§3.3.2, Laplace), viscous (§3.3.3, nonlinear viscous sheet after a Stokes pass for the ink "
             "thickness), auto (Stokes if its largest local stretch rate stays <= --stokes-stretch-limit, else the "
             "viscous sheet for the whole dip; §3.3.5.2)")
    ink_thickness: bool = option(
        True, help="viscous sheet with uniform thickness (no Δh = 0.05·t mm from the pattern, §3.3.4)",
        cli="--no-ink-thickness", group=FILM)
    stokes_stretch_limit: float = option(
        STOKES_STRETCH_LIMIT, range=POSITIVE, cli="--stokes-stretch-limit", group=FILM,
        help="auto: largest local stretch rate σ1-1 the Stokes result is kept with ({default}, §3.3.5.2); a Stokes "
             "map beyond it is not ok")
    # the GUI's preview preset prints at 50 dpi: a draft in seconds (the pipeline's 300 dpi is the print)
    dpi: int = option(300, range=between(1, 2400), help="printer resolution", cli="--dpi", group=PRINT, preview=50)
    pixel_map: str = option(
        "lattice", choices=PIXEL_MAPS, cli="--pixel-map", group=PRINT,
        help="lattice: track film particles every --track-spacing mm and interpolate to the pixels (own particles "
             "where a lattice triangle is torn); particles: one per pixel (§3.3.6) ({default})")
    track_spacing_mm: float = option(0.5, unit="mm", range=POSITIVE, help="lattice spacing", cli="--track-spacing",
                                     group=PRINT)
    lattice_max_stretch: float = option(
        4.0, range=POSITIVE, group=PRINT,
        help="lattice triangles stretched more (edge > this x spacing) count as torn: their pixels get own particles")
    depth_step_mm: float = option(0.5, unit="mm", range=POSITIVE, help="object travel per time step (v_d·dt)",
                                  cli="--depth-step", group=NUMERICS)
    contour_edge_mm: float = option(1.0, unit="mm", range=POSITIVE, help="Γs edge length (§3.3.5.1)",
                                    cli="--contour-edge", group=NUMERICS)
    min_angle_deg: float = option(30.0, unit="°", range=between(0, 34, lo_open=True),
                                  help="min triangle angle of the film mesh (Triangle)", group=NUMERICS)
    max_area_mm2: float = option(100.0, unit="mm²", range=POSITIVE, help="max film triangle area", cli="--max-area",
                                 group=NUMERICS)
    theta_max_deg: float = option(170.0, unit="°", range=between(90, 180, lo_open=True, hi_open=True),
                                  help="bound on eq 3.1's θ, degrees ({default})", cli="--theta-max", group=NUMERICS)
    youngs_modulus_mpa: float = option(1.82, unit="MPa", range=POSITIVE, help="Y of the viscous sheet (eq 3.4)",
                                       cli="--youngs-modulus", group=FILM)
    poisson: float = option(0.5, range=between(0, 0.5), help="Poisson ratio ν", cli="--poisson", group=FILM)
    density_kg_m3: float = option(1300.0, unit="kg/m³", range=POSITIVE, help="film density", cli="--density",
                                  group=FILM)
    thickness_mm: float = option(0.5, unit="mm", range=POSITIVE, help="film thickness h0", cli="--thickness",
                                 group=FILM)
    preview: bool = option(True, help="skip preview.png", cli="--no-preview", group=PRINT)
    threads: int | None = option(None, default_text="all cores", help="cap the native threads (>= 1)")
    all_operators: bool = option(
        False, cli="--all-operators", group=FILM,
        help="run what the scene does not need (benchmarks): the viscous sheet under --film-model auto where Stokes "
             "suffices, the ink pass on a blank pattern")

    def frame(self) -> FilmFrame:
        if self.film_frame == "rect":
            return FilmFrame("rect", float(self.film_size_mm[0]), float(self.film_size_mm[1]))
        if self.film_frame.startswith("circle:"):
            try:
                r = float(self.film_frame.split(":", 1)[1])
            except ValueError:
                raise InputError(None, f"--film-frame circle:RADIUS needs a number (got '{self.film_frame}')") from None
            if not (math.isfinite(r) and r > 0):
                raise InputError(None, f"--film-frame circle:RADIUS: the radius must be a positive number (got '{self.film_frame}')")
            return FilmFrame("circle", 2 * r, 2 * r, r)
        raise InputError(None, f"--film-frame must be 'rect' or 'circle:RADIUS' (got '{self.film_frame}')")

    def validate(self) -> None:
        def pos(name, v):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(None, f"{name} must be a positive finite number (got {v})")

        if self.model_path is None:
            raise InputError(None, "a MODEL file is needed")
        if len(self.pose) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in self.pose):
            raise InputError(None, f"--pose must be 6 finite numbers RX,RY,RZ,TX,TY,TZ (got {self.pose})")
        if self.pose[5] < 0:
            raise InputError(None, f"--pose TZ = {self.pose[5]:g} mm: the object must start above the water (TZ >= 0)")
        if len(self.film_size_mm) != 2:
            raise InputError(None, "--film-size must be WxH in mm")
        if isinstance(self.dip_speed_mm_s, (int, float)) and self.dip_speed_mm_s == 0:
            raise InputError(None, "--dip-speed 0: the object never reaches the water")
        for name, v in (("--film-size width", self.film_size_mm[0]), ("--film-size height", self.film_size_mm[1]),
                        ("--dip-speed", self.dip_speed_mm_s), ("--depth-step", self.depth_step_mm),
                        ("--contour-edge", self.contour_edge_mm), ("--max-area", self.max_area_mm2),
                        ("--scale", self.scale), ("--thickness", self.thickness_mm), ("--travel", self.travel_mm),
                        ("--track-spacing", self.track_spacing_mm), ("--youngs-modulus", self.youngs_modulus_mpa),
                        ("--density", self.density_kg_m3), ("--stokes-stretch-limit", self.stokes_stretch_limit),
                        ("lattice max stretch", self.lattice_max_stretch)):
            pos(name, float(v) if isinstance(v, (int, float)) else v)
        if not (isinstance(self.dpi, int) and 1 <= self.dpi <= 2400):
            raise InputError(None, f"--dpi must be an integer in 1..2400 (got {self.dpi})")
        if not (0 < self.min_angle_deg <= 34):
            raise InputError(None, f"min angle {self.min_angle_deg}° outside (0, 34]: Triangle cannot guarantee it")
        if not (90 < self.theta_max_deg < 180):
            raise InputError(None, f"--theta-max (the θ bound) {self.theta_max_deg}° must lie in (90, 180)")
        if not (isinstance(self.poisson, (int, float)) and 0 <= self.poisson <= 0.5):
            raise InputError(None, f"--poisson must lie in [0, 0.5] (got {self.poisson})")
        if self.film_model not in FILM_MODELS:
            raise InputError(None, f"--film-model must be one of {', '.join(FILM_MODELS)} (got '{self.film_model}')")
        if self.film_model != "stokes":
            if importlib.util.find_spec("fabsim.sim.hydrographics.viscous_sheet") is None:
                raise InputError(None, f"--film-model {self.film_model}: the viscous sheet is not built in")
        if self.pixel_map not in PIXEL_MAPS:
            raise InputError(None, f"--pixel-map must be one of {', '.join(PIXEL_MAPS)} (got '{self.pixel_map}')")
        if self.dip_speed_mm_s > 50:
            raise InputError(None, f"--dip-speed {self.dip_speed_mm_s} mm/s is far outside the thesis' 0-10 mm/s")
        self.frame()
        resource_guard.check(self.resource_needs())

    def resource_needs(self) -> list:
        """The run's largest arrays (resource_guard.Need): the pattern's pixels, the tracked
        film particles and the film mesh, whose Γs is at most about twice the frame's outline."""
        fr, mm = self.frame(), format_value
        w, h = fr.width_mm, fr.height_mm
        film = f"--film-frame {self.film_frame}" if fr.kind == "circle" else f"--film-size {mm(w)}x{mm(h)} mm"
        pixels = (w / 25.4 * self.dpi) * (h / 25.4 * self.dpi)
        s = self.track_spacing_mm
        particles = pixels if self.pixel_map == "particles" else (w / s + 2) * (h / s + 2)
        tracked = (f"--pixel-map particles at --dpi {self.dpi}" if self.pixel_map == "particles"
                   else f"--track-spacing {mm(s)} mm")
        contour = 2 * 2 * (w + h) / self.contour_edge_mm
        triangles = w * h / (0.5 * self.max_area_mm2) + CONTOUR_TRIANGLES_PER_VERTEX * contour
        return [resource_guard.Need(f"the pattern (--dpi {self.dpi} over {film})", pixels, "pixels",
                                    PATTERN_BYTES_PER_PIXEL),
                resource_guard.Need(f"the tracked film ({tracked} over {film})", particles, "particles",
                                    PARTICLE_BYTES),
                resource_guard.Need(f"the film mesh (--max-area {mm(self.max_area_mm2)} mm² and --contour-edge "
                                    f"{mm(self.contour_edge_mm)} mm over {film})", triangles, "triangles",
                                    FILM_BYTES_PER_TRIANGLE)]



@dataclass
class MultiImmersionInputs:
    """Everything one multi-immersion run needs.

    directions     list of (dx,dy,dz), model frame, in dipping order
    film_settings  HydrographInputs fields shared by the fast and the full runs
                   (film_size_mm, film_frame, dip_speed_mm_s, travel_mm, theta_max_deg, ...)
    fast_settings  overrides of dip_stretch.FAST_SETTINGS for the segmentation's Stokes runs
    full_settings  HydrographInputs fields of the full runs only (dpi, depth_step_mm, ...)
    """

    model_path: str = option(help="textured model: OBJ, PLY, STL, OFF or GLB (closed surface)", group=POSE)
    directions: list = option(help="dipping directions (dx,dy,dz), model frame, in dipping order", group=MULTI)
    texture_path: str | None = option(None, help="texture image (with the model's UVs)", group=POSE)
    units: str = option("mm", choices=tuple(UNIT_SCALE_MM), help="units of the model file", group=POSE)
    scale: float = option(1.0, range=POSITIVE, help="extra uniform scale of the model", group=POSE)
    up: str | None = option(None, choices=tuple(UP_AXES), default_text=UP_DEFAULT_TEXT, group=POSE,
                            help=UP_HELP + "; the directions' frame")
    # the CLI's --rotate (shared with the single dip) and the GUI's Model panel set it
    rotate_deg: tuple = option((0.0, 0.0, 0.0), unit="°", group=POSE,
                               help="after --up, RX,RY,RZ degrees (x, then y, then z): the placed model the "
                                    "directions are relative to")
    base_cut: str = base_cut_option(POSE, cli=None)
    seam_width_mm: float = option(
        SEAM_WIDTH_MM, unit="mm", range=POSITIVE, cli="--seam-width", group=MULTI,
        help="H of eq 3.7: the seam weight falls to 0 this geodesic distance (mm) outside a region ({default})")
    seam_cost_mm: float = option(
        SEAM_COST_MM, unit="mm", range=at_least(0.0), cli="--seam-cost", group=MULTI,
        help="λ of the segmentation's energy: stretch-area (mm² of σ1 − 1) one mm of seam is worth; 0 = each "
             "triangle's least-stretch dip, larger = fewer, rounder regions ({default})")
    min_region_area_mm2: float = option(
        MIN_REGION_AREA_MM2, unit="mm²", range=at_least(0.0), cli="--min-region-area", group=MULTI,
        help="regions smaller than this are merged into their best neighbour ({default})")
    # the GUI's preview runs the fast Stokes film
    film_model: str = option("viscous", choices=FILM_MODELS, group=FILM, preview="stokes",
                             help="the full runs' film model (§3.5.2: the viscous sheet)")
    ink_thickness: bool = option(True, help="the full runs' viscous sheet takes the ink thickness of its own print",
                                 group=FILM)
    film_settings: dict = option(default_factory=dict, help="HydrographInputs fields of the fast and the full runs")
    fast_settings: dict = option(default_factory=dict, help="overrides of dip_stretch.FAST_SETTINGS")
    full_settings: dict = option(default_factory=dict, help="HydrographInputs fields of the full runs only")
    preview: bool = option(True, help="skip preview.png", group=PRINT)
    threads: int | None = option(None, default_text="all cores", help="cap the native threads (>= 1)")
    directions_source: str | None = option(None, help="'--directions', a file name, or 'auto'")
    directions_info: dict | None = option(None, help="how they were chosen (a search's account), into the report")

    def to_placed(self) -> np.ndarray:
        """(3,3) R·U: the file's frame to the placed model's (--up, then --rotate)."""
        return model_io.rotation_xyz(self.rotate_deg) @ model_io.up_matrix(model_io.resolve_up(self.model_path,
                                                                                                 self.up))

    def file_directions(self, d: np.ndarray) -> np.ndarray:
        """(k,3) directions given in the placed model's frame (after --up and --rotate), in the
        model file's own frame (where the dips are computed: dip_stretch places the file's
        vertices). Placed = R·U·file, so a row direction goes back as d·R·U."""
        return np.asarray(d, dtype=np.float64) @ self.to_placed()

    def unit_directions(self) -> np.ndarray:
        """(k,3) unit directions; InputError on a bad, repeated or missing one."""
        where = self.directions_source if self.directions_source not in (None, "--directions") else None
        if self.directions is None or len(self.directions) == 0:
            raise InputError(where, "no dipping directions given")
        d = []
        for n, v in enumerate(self.directions):
            try:
                d.append(parse_direction(v, where))
            except InputError as exc:
                raise InputError(where, f"{'' if where else '--directions: '}direction {n + 1}: {exc.problem}") from None
        d = np.array(d)
        for i in range(len(d)):
            for j in range(i):
                ang = math.degrees(math.acos(max(-1.0, min(1.0, float(d[i] @ d[j])))))
                if ang < SAME_DIRECTION_DEG:
                    raise InputError(where, f"{'' if where else '--directions: '}direction {i + 1} repeats direction "
                                     f"{j + 1} ({ang:.2g}° apart): "
                                     "each dip needs its own direction")
        return d

    def validate(self) -> np.ndarray:
        d = self.unit_directions()
        if not (isinstance(self.seam_width_mm, (int, float)) and math.isfinite(self.seam_width_mm)
                and self.seam_width_mm > 0):
            raise InputError(None, f"--seam-width must be a positive number of mm (got {self.seam_width_mm})")
        if self.film_model not in FILM_MODELS:
            raise InputError(None, f"--film-model must be one of {', '.join(FILM_MODELS)} (got '{self.film_model}')")
        for name, v in (("--seam-cost", self.seam_cost_mm), ("--min-region-area", self.min_region_area_mm2)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(None, f"{name} must be a finite number >= 0 (got {v})")
        if len(self.rotate_deg) != 3 or not all(isinstance(a, (int, float)) and math.isfinite(a)
                                                for a in self.rotate_deg):
            raise InputError(None, f"--rotate must be 3 finite numbers RX,RY,RZ (got {self.rotate_deg})")
        for name, s in (("film", self.film_settings), ("fast", self.fast_settings), ("full", self.full_settings)):
            bad = sorted(set(s) & set(MULTI_IMMERSION_OWN_FIELDS))
            if bad:
                raise InputError(None, f"{name} settings may not set {', '.join(bad)} (the multi-immersion run does)")
        # the full runs' settings, checked before any simulation
        HydrographInputs(model_path=self.model_path, units=self.units, scale=self.scale,
                         film_model=self.film_model, ink_thickness=self.ink_thickness,
                         **{**self.film_settings, **self.full_settings}).validate()
        if self.texture_path is not None:
            model_io.read_texture(self.texture_path)
        return d



def parse_film_size(text: str) -> tuple[float, float]:
    """'a4' | 'a3' | 'WxH' (mm) -> (W, H)."""
    t = text.strip().lower()
    if t in FILM_SIZES_MM:
        return FILM_SIZES_MM[t]
    try:
        w, h = (float(v) for v in t.split("x"))
    except ValueError:
        raise InputError(None, f"--film-size must be a4, a3 or WxH in mm (got '{text}')") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise InputError(None, f"--film-size must be positive (got '{text}')")
    return (w, h)


def parse_directions(text: str) -> tuple[list, str]:
    """`--directions` value -> (list of 3-lists, source): "dx,dy,dz;dx,dy,dz;..." or a
    JSON file holding [[dx,dy,dz], ...] or {"directions": [[...], ...]}.
    Raises InputError naming the file or the option."""
    t = (text or "").strip()
    p = Path(t)
    if t.lower().endswith(".json") or p.is_file():
        text = read_input_text(p, "directions file")
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise InputError(p, f"not a readable JSON directions file ({' '.join(str(exc).split())})") from None
        if isinstance(data, dict):
            data = data.get("directions")
        if not isinstance(data, list) or not data:
            raise InputError(p, "directions file must hold a non-empty list [[dx,dy,dz], ...] or "
                             "{\"directions\": [...]}")
        out = []
        for n, v in enumerate(data):
            if not (isinstance(v, (list, tuple)) and len(v) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                raise InputError(p, f"direction {n + 1} must be 3 numbers [dx, dy, dz] (got {json.dumps(v)})")
            out.append([float(x) for x in v])
        return out, str(p)
    if not t:
        raise InputError(None, "--directions needs \"dx,dy,dz;dx,dy,dz;...\" or a JSON file")
    out = []
    for n, part in enumerate(t.split(";")):
        part = part.strip()
        if not part and n == len(t.split(";")) - 1 and n > 0:
            continue  # a trailing ';'
        try:
            v = [float(x) for x in part.split(",")]
        except ValueError:
            raise InputError(None, f"--directions: direction {n + 1} '{part}' is not 3 comma-separated numbers "
                             "(expected \"dx,dy,dz;dx,dy,dz;...\")") from None
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise InputError(None, f"--directions: direction {n + 1} '{part}' must be 3 finite numbers dx,dy,dz")
        out.append(v)
    return out, "--directions"


def parse_direction(direction, where=None, mount_up=None) -> np.ndarray:
    """A dipping direction (3 numbers) -> (3,) unit vector, or InputError.

    where: the file or option to name in the error (None: an option).
    mount_up: (3,) unit vector, the placed model's +z in the frame of `direction`
    (None: +z itself); the mount grips that side, so d·mount_up must be < 0."""
    try:
        d = np.asarray(direction, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(where, f"a dipping direction must be 3 numbers dx,dy,dz (got {direction!r})") from None
    if d.size != 3 or not np.all(np.isfinite(d)):
        raise InputError(where, f"a dipping direction must be 3 finite numbers dx,dy,dz (got {direction!r})")
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        raise InputError(where, f"dipping direction {format_direction(d)} is the zero vector: it gives no way into the water")
    d = d / n
    up = np.array([0.0, 0.0, 1.0]) if mount_up is None else np.asarray(mount_up, dtype=np.float64)
    if float(d @ up) >= -UP_TOLERANCE:
        raise InputError(where, f"dipping direction {format_direction(d)} points up out of the water (or sideways): the mount "
                         "holds the model from its +z side, so the direction of travel must have dz < 0 in the "
                         "model's frame")
    return d


def format_direction(d) -> str:
    """(3,) -> '(x, y, z)' at 3 significant digits, for messages."""
    return "(" + ", ".join(f"{v:.3g}" for v in np.asarray(d).reshape(-1)) + ")"

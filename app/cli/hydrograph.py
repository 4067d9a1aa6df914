"""`fabsim hydrograph MODEL [--texture IMG] --out DIR [options]` (thesis ch. 3).

Kept apart from cli.py so the hydrographics options live next to their
pipeline; cli.py only registers the subcommand. Nothing heavy is imported
until the command runs.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish, floats
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.auto_directions import check_n, choose_directions, directions_info
from fabsim.sim.hydrographics.multi_immersion import MultiImmersionInputs, parse_directions, run_multi_immersion
from fabsim.sim.hydrographics.pipeline import HydrographInputs, parse_film_size, run_hydrograph


def add_hydrograph_command(sub) -> None:
    """Register the `hydrograph` subcommand on an argparse subparsers object."""

    p = sub.add_parser("hydrograph", help="simulate hydrographic printing (one immersion) and compute the film's "
                       "pre-distorted pattern")
    p.add_argument("model", nargs="?", help="textured model: OBJ, PLY, STL, OFF or GLB (closed surface)")
    add_common(p)
    g = p.add_argument_group("model and pose")
    g.add_argument("--texture", help="texture image (with the model's UVs)")
    g.add_argument("--units", default="mm", choices=["mm", "cm", "m", "in"], help="units of the model file")
    g.add_argument("--scale", type=float, default=1.0, help="extra uniform scale of the model")
    g.add_argument("--pose", default="0,0,0,0,0,0",
                   help="RX,RY,RZ,TX,TY,TZ: degrees about the model's bounding-box centre (x, then y, then z), "
                        "then footprint centre at TX,TY mm from the film centre and lowest point TZ mm above the "
                        "water (default 0,0,0,0,0,0)")
    g.add_argument("--pose-file", help="calibration JSON instead of --pose: {\"matrix\": 4x4 rigid transform model->film "
                   "(mm)} as measured by the depth camera/ICP (§3.4), or {\"rotation_deg\": [..], \"translation_mm\": [..]}")
    g.add_argument("--travel", type=float, default=400.0, help="the vertical motor's stroke, mm (400)")
    g = p.add_argument_group("film and dipping (thesis §3.3, §3.6)")
    g.add_argument("--film-size", default="a4", help="a4 (210x297), a3, or WxH in mm (a4)")
    g.add_argument("--film-frame", default="rect", help="rect (taped film edge) or circle:RADIUS mm")
    g.add_argument("--dip-speed", type=float, default=5.0, help="v_d, mm/s (5)")
    g.add_argument("--film-model", default=None, choices=["stokes", "viscous", "auto"],
                   help="stokes (§3.3.2, Laplace), viscous (§3.3.3, nonlinear viscous sheet after a Stokes pass "
                        "for the ink thickness), auto (Stokes while the local stretch rate stays <= 0.3, else "
                        "viscous; §3.3.5.2) (stokes; with --directions: viscous, as the thesis' §3.5.2)")
    g.add_argument("--stokes-stretch-limit", type=float, default=0.3,
                   help="auto: largest local stretch rate σ1-1 the Stokes result is kept with (0.3, §3.3.5.2)")
    g.add_argument("--no-ink-thickness", action="store_true",
                   help="viscous sheet with uniform thickness (no Δh = 0.05·t mm from the pattern, §3.3.4)")
    g.add_argument("--youngs-modulus", type=float, default=1.82, help="Y of the viscous sheet, MPa (1.82)")
    g.add_argument("--poisson", type=float, default=0.5, help="Poisson ratio ν (0.5)")
    g.add_argument("--density", type=float, default=1300.0, help="film density, kg/m³ (1300)")
    g.add_argument("--thickness", type=float, default=0.5, help="film thickness h0, mm (0.5)")
    g.add_argument("--all-operators", action="store_true",
                   help="run what the scene does not need (benchmarks): the viscous sheet under --film-model auto "
                        "where Stokes suffices, the ink pass on a blank pattern")
    g = p.add_argument_group("numerics")
    g.add_argument("--depth-step", type=float, default=0.5, help="object travel per time step, mm (0.5)")
    g.add_argument("--contour-edge", type=float, default=1.0, help="Γs edge length, mm (1)")
    g.add_argument("--max-area", type=float, default=100.0, help="max film triangle area, mm² (100)")
    g.add_argument("--theta-max", type=float, default=170.0, help="bound on eq 3.1's θ, degrees (170)")
    g = p.add_argument_group("print")
    g.add_argument("--dpi", type=int, default=300, help="printer resolution (300)")
    g.add_argument("--pixel-map", default="lattice", choices=["lattice", "particles"],
                   help="lattice: track film particles every --track-spacing mm and interpolate to the pixels "
                        "(own particles where a lattice triangle is torn); particles: one per pixel (§3.3.6) (lattice)")
    g.add_argument("--track-spacing", type=float, default=0.5, help="lattice spacing, mm (0.5)")
    g.add_argument("--no-preview", action="store_true", help="skip preview.png")
    g = p.add_argument_group("multi-immersion (thesis §3.5)")
    g.add_argument("--directions",
                   help="dip several times: \"dx,dy,dz;dx,dy,dz;...\" (model frame, the way the object travels "
                        "into the water, dz < 0: the mount holds the model from its +z side) or a JSON file "
                        "[[dx,dy,dz], ...]; writes pattern_K.png, pattern_K_cmyk.tif, pose_K.json per dip K, "
                        "segmentation.ply/.png, report.json")
    g.add_argument("--seam-width", type=float, default=5.0,
                   help="H of eq 3.7: the seam weight falls to 0 this geodesic distance (mm) outside a region (5)")
    # --auto-directions (sim/hydrographics/auto_directions.py): the search gives the pipeline its directions list
    g.add_argument("--auto-directions", metavar="N",
                   help="choose N dipping directions and their order automatically: every candidate direction "
                        "(a spiral over the allowed hemisphere plus the axis-aligned hand choice) is one fast Stokes "
                        "dip, then the N that cover the reachable surface with the least worst stretch σ1 are "
                        "dipped (the report's directions_choice says what was tried and why; unreachable.png maps "
                        "the surface no direction reaches)")
    g.add_argument("--auto-candidates", type=int, default=24,
                   help="--auto-directions: points of the candidate spiral (24; plus the 5 hand-choice directions)")
    g.add_argument("--auto-refine", type=int, default=0,
                   help="--auto-directions: rounds of local refinement around the chosen directions (0; each round "
                        "4 more fast dips per direction, 15° then 7.5° ... away)")
    g.add_argument("--auto-settings", default="search", choices=["search", "fast"],
                   help="--auto-directions: the candidates' fast dips at dip_stretch's SEARCH_SETTINGS (25 dpi, "
                        "1.5 mm; ~0.5 s a dip on the cow) or FAST_SETTINGS (50 dpi, 1 mm, as the segmentation; "
                        "~2 s) (search)")
    p.set_defaults(func=cmd_hydrograph)


def cmd_hydrograph(args: argparse.Namespace) -> int:
    if args.model is None:
        raise InputError(None, "a MODEL file is needed: fabsim hydrograph MODEL --out DIR")
    directions = _directions_from_args(args)
    if directions is not None:
        return cmd_multi_immersion(args, *directions)
    inputs = HydrographInputs(
        model_path=args.model, texture_path=args.texture, units=args.units, scale=args.scale,
        pose=floats(args.pose, 6, "--pose"), pose_file=args.pose_file, travel_mm=args.travel,
        film_size_mm=parse_film_size(args.film_size), film_frame=args.film_frame, dip_speed_mm_s=args.dip_speed,
        film_model=args.film_model or "stokes", ink_thickness=not args.no_ink_thickness, all_operators=args.all_operators,
        stokes_stretch_limit=args.stokes_stretch_limit,
        youngs_modulus_mpa=args.youngs_modulus, poisson=args.poisson, density_kg_m3=args.density,
        thickness_mm=args.thickness, dpi=args.dpi, pixel_map=args.pixel_map, track_spacing_mm=args.track_spacing,
        depth_step_mm=args.depth_step, contour_edge_mm=args.contour_edge, max_area_mm2=args.max_area,
        theta_max_deg=args.theta_max, preview=not args.no_preview, threads=args.threads)
    out_dir = Path(args.out or "out/hydrograph")
    report = run_hydrograph(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    return finish(report, out_dir, args)


def _directions_from_args(args):
    """(directions, source, info) for a multi-immersion run, or None for a single dip.

    One list of directions feeds the pipeline; `--directions` gives it here
    (a search for the directions would give it the same way, with its account
    as `info`)."""
    if getattr(args, "auto_directions", None) is not None:   # the search (sim/hydrographics/auto_directions.py)
        return _auto_directions_from_args(args)
    if getattr(args, "directions", None) is None:
        return None
    if args.pose != "0,0,0,0,0,0" or args.pose_file:
        raise InputError(None, "--directions sets each dip's pose itself: drop --pose/--pose-file")
    dirs, source = parse_directions(args.directions)
    return dirs, source, None


def cmd_multi_immersion(args: argparse.Namespace, directions: list, source: str, info: dict | None = None) -> int:
    """`fabsim hydrograph MODEL --directions ...`: the multi-immersion pipeline (sim/multi_immersion)."""
    film = {"film_size_mm": parse_film_size(args.film_size), "film_frame": args.film_frame,
            "dip_speed_mm_s": args.dip_speed, "travel_mm": args.travel, "theta_max_deg": args.theta_max}
    full = {"stokes_stretch_limit": args.stokes_stretch_limit, "youngs_modulus_mpa": args.youngs_modulus,
            "poisson": args.poisson, "density_kg_m3": args.density, "thickness_mm": args.thickness,
            "dpi": args.dpi, "pixel_map": args.pixel_map, "track_spacing_mm": args.track_spacing,
            "depth_step_mm": args.depth_step, "contour_edge_mm": args.contour_edge, "max_area_mm2": args.max_area,
            "all_operators": args.all_operators}
    inputs = MultiImmersionInputs(
        model_path=args.model, directions=directions, texture_path=args.texture, units=args.units,
        scale=args.scale, seam_width_mm=args.seam_width, film_model=args.film_model or "viscous",
        ink_thickness=not args.no_ink_thickness, film_settings=film, full_settings=full,
        preview=not args.no_preview, threads=args.threads, directions_source=source, directions_info=info)
    out_dir = Path(args.out or "out/hydrograph")
    report = run_multi_immersion(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    return finish(report, out_dir, args)


def _auto_directions_from_args(args):
    """`--auto-directions N`: (directions in dip order, 'auto', the search's account)."""
    if getattr(args, "directions", None) is not None:
        raise InputError(None, "give either --directions or --auto-directions N, not both")
    if args.pose != "0,0,0,0,0,0" or args.pose_file:
        raise InputError(None, "--auto-directions sets each dip's pose itself: drop --pose/--pose-file")
    n = check_n(args.auto_directions)
    if args.auto_candidates < 1:
        raise InputError(None, f"--auto-candidates must be >= 1 (got {args.auto_candidates})")
    if args.auto_refine < 0:
        raise InputError(None, f"--auto-refine must be >= 0 (got {args.auto_refine})")
    # the same film as cmd_multi_immersion's fast dips, so the search sees the dips the pipeline makes
    film = {"film_size_mm": parse_film_size(args.film_size), "film_frame": args.film_frame,
            "dip_speed_mm_s": args.dip_speed, "travel_mm": args.travel, "theta_max_deg": args.theta_max}
    printer = ProgressPrinter(args.quiet)
    choice = choose_directions(args.model, n, candidates=args.auto_candidates, units=args.units, scale=args.scale,
                               threads=args.threads, refine=args.auto_refine, settings=args.auto_settings,
                               progress=lambda f, m: printer(f, f"auto directions: {m}"), **film)
    return [d.tolist() for d in choice.directions], "auto", directions_info(choice)

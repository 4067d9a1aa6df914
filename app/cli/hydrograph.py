"""`fabsim hydrograph MODEL [--texture IMG] --out DIR [options]` (thesis ch. 3).

Kept apart from cli.py so the hydrographics options live next to their
pipeline; cli.py only registers the subcommand. Nothing heavy is imported
until the command runs.
"""
from __future__ import annotations

import argparse
import inspect
from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish
from fabsim.app.cli.options import add_options, inputs_from_args, option_values
from fabsim.sim.base_cut import parse_base_cut
from fabsim.sim.errors import InputError
from fabsim.sim.model_io import resolve_up, rotation_xyz, up_matrix
from fabsim.sim.hydrographics.auto_directions import check_n, choose_directions, directions_info, REFINE_ROUNDS, SPIRAL_COUNT
from fabsim.sim.hydrographics.inputs import FILM, HYDROGRAPH_GROUPS, HydrographInputs, MULTI, MultiImmersionInputs, parse_directions, POSE
from fabsim.sim.hydrographics.multi_immersion import run_multi_immersion
from fabsim.sim.hydrographics.pipeline import run_hydrograph
from fabsim.sim.options import default_of, format_value, meta, parse_floats


# HydrographInputs fields that a multi-immersion run's fast dips share with its full runs, and
# those of the full runs only (MultiImmersionInputs.film_settings / full_settings)
FILM_FIELDS = ("film_size_mm", "film_frame", "dip_speed_mm_s", "travel_mm", "theta_max_deg")
FULL_FIELDS = ("stokes_stretch_limit", "youngs_modulus_mpa", "poisson", "density_kg_m3", "thickness_mm", "dpi",
               "pixel_map", "track_spacing_mm", "depth_step_mm", "contour_edge_mm", "max_area_mm2", "all_operators")
# the placement of a model: the spelling thermoform and fit-material use too; --pose (both in one) stays
ROTATE_HELP = ("after --up, RX,RY,RZ degrees about the model's bounding-box centre (x, then y, then z); with --offset the "
               "canonical spelling of --pose (default {})")
OFFSET_HELP = ("TX,TY[,TZ] mm: footprint centre from the film centre, lowest point TZ above the water "
               "(default {})")


def add_hydrograph_command(sub) -> None:
    """Register the `hydrograph` subcommand on an argparse subparsers object."""

    p = sub.add_parser("hydrograph", help="simulate hydrographic printing (one immersion) and compute the film's "
                       "pre-distorted pattern")
    p.add_argument("model", nargs="?", help=meta(HydrographInputs, "model_path").help)
    add_common(p)
    groups = {title: p.add_argument_group(title) for title in HYDROGRAPH_GROUPS}
    pose = default_of(HydrographInputs, "pose")
    groups[POSE].add_argument("--rotate", default=None, metavar="ROTATE", help=ROTATE_HELP.format(format_value(pose[:3])))
    groups[POSE].add_argument("--offset", default=None, metavar="OFFSET", help=OFFSET_HELP.format(format_value(pose[3:])))
    add_options(p, HydrographInputs, skip=("film_model",), groups=groups)
    groups[FILM].add_argument(
        "--film-model", default=None, choices=meta(HydrographInputs, "film_model").choices,
        help=f"{meta(HydrographInputs, 'film_model').help} ({default_of(HydrographInputs, 'film_model')}; with "
             f"--directions: {default_of(MultiImmersionInputs, 'film_model')}, as the thesis' §3.5.2)")
    add_options(p, MultiImmersionInputs, groups=groups)
    g = groups[MULTI]
    g.add_argument("--directions",
                   help="dip several times: \"dx,dy,dz;dx,dy,dz;...\" (model frame, the way the object travels "
                        "into the water, dz < 0: the mount holds the model from its +z side) or a JSON file "
                        "[[dx,dy,dz], ...]; writes pattern_K.png, pattern_K_cmyk.tif, pose_K.json per dip K, "
                        "segmentation.ply/.png, report.json")
    # --auto-directions (sim/hydrographics/auto_directions.py): the search gives the pipeline its directions list
    g.add_argument("--auto-directions", metavar="N",
                   help="choose N dipping directions and their order automatically: every candidate direction "
                        "(a spiral over the allowed hemisphere plus the axis-aligned hand choice) is one fast Stokes "
                        "dip, then the N that cover the reachable surface with the least worst stretch σ1 are "
                        "dipped (the report's directions_choice says what was tried and why; unreachable.png maps "
                        "the surface no direction reaches)")
    g.add_argument("--auto-candidates", type=int, default=SPIRAL_COUNT,
                   help=f"--auto-directions: points of the candidate spiral ({SPIRAL_COUNT}; plus the 5 hand-choice "
                        "directions)")
    g.add_argument("--auto-refine", type=int, default=REFINE_ROUNDS,
                   help=f"--auto-directions: rounds of local refinement around the chosen directions ({REFINE_ROUNDS}; "
                        "each round 4 more fast dips per direction, 15° then 7.5° ... away)")
    settings = inspect.signature(choose_directions).parameters["settings"].default  # the search's own default
    g.add_argument("--auto-settings", default=settings, choices=["search", "fast"],
                   help="--auto-directions: the candidates' fast dips at dip_stretch's SEARCH_SETTINGS (25 dpi, "
                        "1.5 mm; ~0.5 s a dip on the cow) or FAST_SETTINGS (50 dpi, 1 mm, as the segmentation; "
                        f"~2 s) ({settings})")
    p.set_defaults(func=cmd_hydrograph)


def pose_from_args(args: argparse.Namespace) -> tuple:
    """RX,RY,RZ,TX,TY,TZ from --rotate/--offset (canonical) or --pose (both at once), not both."""
    pose = option_values(HydrographInputs, args, ("pose",))["pose"]
    if args.rotate is None and args.offset is None:
        return pose
    if args.pose != format_value(default_of(HydrographInputs, "pose")):
        raise InputError(None, "give --rotate/--offset or --pose, not both")
    rotate = parse_floats(args.rotate, 3, "--rotate") if args.rotate is not None else pose[:3]
    if args.offset is None:
        return rotate + pose[3:]
    n = len(args.offset.split(","))
    offset = parse_floats(args.offset, 3 if n == 3 else 2, "--offset")
    return rotate + offset + pose[3 + len(offset):]


def dip_position_options(args: argparse.Namespace) -> list[str]:
    """The options given that position the model for one dip (--offset, --pose-file,
    --pose): multi-immersion positions each dip itself, so they are refused there;
    --up and --rotate place the model its directions are relative to."""
    return [name for name, on in (("--offset", args.offset is not None), ("--pose-file", bool(args.pose_file)),
                                  ("--pose", args.pose != format_value(default_of(HydrographInputs, "pose"))))
            if on]


def hydrograph_inputs_from_args(args: argparse.Namespace) -> HydrographInputs:
    """The single dip's HydrographInputs from `fabsim hydrograph`'s arguments."""
    return inputs_from_args(HydrographInputs, args, model_path=args.model, pose=pose_from_args(args),
                            film_model=args.film_model or default_of(HydrographInputs, "film_model"))


def cmd_hydrograph(args: argparse.Namespace) -> int:
    if args.model is None:
        raise InputError(None, "a MODEL file is needed: fabsim hydrograph MODEL --out DIR")
    directions = _directions_from_args(args)
    if directions is not None:
        return cmd_multi_immersion(args, *directions)
    inputs = hydrograph_inputs_from_args(args)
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
    given = dip_position_options(args)
    if given:
        raise InputError(None, f"--directions sets each dip's pose itself: drop {'/'.join(given)} (--up and "
                         "--rotate place the model the directions are relative to)")
    dirs, source = parse_directions(args.directions)
    return dirs, source, None


def cmd_multi_immersion(args: argparse.Namespace, directions: list, source: str, info: dict | None = None) -> int:
    """`fabsim hydrograph MODEL --directions ...`: the multi-immersion pipeline (sim/multi_immersion)."""
    inputs = inputs_from_args(
        MultiImmersionInputs, args, model_path=args.model, directions=directions,
        film_model=args.film_model or default_of(MultiImmersionInputs, "film_model"),
        film_settings=option_values(HydrographInputs, args, FILM_FIELDS),
        full_settings=option_values(HydrographInputs, args, FULL_FIELDS), directions_source=source,
        directions_info=info, rotate_deg=tuple(pose_from_args(args)[:3]))
    out_dir = Path(args.out or "out/hydrograph")
    report = run_multi_immersion(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    return finish(report, out_dir, args)


def _auto_directions_from_args(args):
    """`--auto-directions N`: (directions in dip order, 'auto', the search's account)."""
    if getattr(args, "directions", None) is not None:
        raise InputError(None, "give either --directions or --auto-directions N, not both")
    given = dip_position_options(args)
    if given:
        raise InputError(None, f"--auto-directions sets each dip's pose itself: drop {'/'.join(given)} (--up and "
                         "--rotate place the model the directions are relative to)")
    n = check_n(args.auto_directions)
    if args.auto_candidates < 1:
        raise InputError(None, f"--auto-candidates must be >= 1 (got {args.auto_candidates})")
    if args.auto_refine < 0:
        raise InputError(None, f"--auto-refine must be >= 0 (got {args.auto_refine})")
    # the same film as cmd_multi_immersion's fast dips, so the search sees the dips the pipeline makes
    film = option_values(HydrographInputs, args, FILM_FIELDS)
    printer = ProgressPrinter(args.quiet)
    # the search's candidates are relative to the placed model (--up, --rotate), as MultiImmersionInputs.directions
    frame = rotation_xyz(pose_from_args(args)[:3]) @ up_matrix(resolve_up(args.model, args.up))
    choice = choose_directions(args.model, n, candidates=args.auto_candidates, units=args.units, scale=args.scale,
                               threads=args.threads, refine=args.auto_refine, settings=args.auto_settings,
                               progress=lambda f, m: printer(f, f"auto directions: {m}"),
                               base_cut=parse_base_cut(args.base_cut), frame=frame, **film)
    return [[float(v) for v in d] for d in choice.directions], "auto", directions_info(choice)

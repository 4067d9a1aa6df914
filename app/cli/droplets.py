"""`fabsim droplets SCENE ...`: the command-line front of sim/droplets/simulation.py (thesis ch. 2).

Kept out of cli.py so the droplet options live next to their pipeline; cli.py only
calls `add_droplets_command(sub)`.
"""
from __future__ import annotations

from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish
from fabsim.app.cli.options import add_options, inputs_from_args
from fabsim.sim.droplets.inputs import DropletInputs, FLOW, SCENE, TOPOLOGY
from fabsim.sim.droplets.simulation import run_droplets, SCENE_DEFAULTS, SCENES
from fabsim.sim.options import default_of, format_value, help_text, meta, options
from fabsim.sim.droplets.view import run_view


# DropletInputs fields whose default SCENE_DEFAULTS gives per scene
SCENE_DEFAULT_FIELDS = tuple(f.name for f, opt in options(DropletInputs) if opt.default_text == SCENE)


def scene_default_text(name: str) -> str:
    """The scenes' value of DropletInputs field `name` (SCENE_DEFAULTS) as --help says it: each
    scene's where few set it, one value where all agree, the scenes per value where two values
    are used, else 'scene default'."""
    values = {scene: format_value(d[name]) for scene, d in SCENE_DEFAULTS.items() if name in d}
    by_value = {}
    for scene, v in values.items():
        by_value.setdefault(v, []).append(scene)
    if not values:
        return SCENE
    if len(values) <= 3:
        return ", ".join(f"{scene} {v}" for scene, v in values.items())
    if len(by_value) == 1 and len(values) == len(SCENE_DEFAULTS):
        return next(iter(by_value))
    if len(by_value) == 2:
        return "; ".join(f"{v}: {', '.join(scenes)}" for v, scenes in by_value.items())
    return SCENE


def droplet_help(name: str) -> str:
    """--help of a DropletInputs option, its scene default spelled out from SCENE_DEFAULTS."""
    opt = meta(DropletInputs, name)
    if opt.default_text != SCENE:
        return help_text(DropletInputs, name)
    unit = f", {opt.unit}" if opt.unit else ""
    return f"{opt.help}{unit} ({scene_default_text(name)})"


def add_droplets_command(sub) -> None:
    w = sub.add_parser("droplets", help="real-time water drops on surface meshes (thesis ch. 2)")
    w.add_argument("scene", choices=SCENES, help=meta(DropletInputs, "scene").help)
    add_common(w)
    groups = add_options(w, DropletInputs, skip=("contact_angle",),
                         helps={name: droplet_help(name) for name in SCENE_DEFAULT_FIELDS})
    # None on the command line: the scene's own angle unless the user gives one (contact_angle_given)
    groups[FLOW].add_argument("--contact-angle", dest="contact_angle", type=float, default=None,
                              help=help_text(DropletInputs, "contact_angle"))
    g = groups[TOPOLOGY]
    off = [scene for scene, d in SCENE_DEFAULTS.items() if d.get("remesh") is False]
    g.add_argument("--remesh", dest="remesh", action="store_true", default=default_of(DropletInputs, "remesh"),
                   help=f"force {meta(DropletInputs, 'remesh').help} on (default: on; off for {', '.join(off)})")
    g.add_argument("--no-remesh", dest="remesh", action="store_false", help=f"{meta(DropletInputs, 'remesh').help} off")
    w.add_argument("--view", action="store_true",
                   help="play the scene live in a VTK window (rain-on-glass: left-drag moves the wiper); "
                        "with --frames N it closes itself after N frames; --out DIR writes the live run's report.json")
    w.set_defaults(func=cmd_droplets)


def droplet_inputs_from_args(args) -> DropletInputs:
    """DropletInputs from `fabsim droplets`' arguments (no --contact-angle: the scene's own angle)."""
    given = args.contact_angle is not None
    return inputs_from_args(DropletInputs, args, scene=args.scene, contact_angle_given=given,
                            contact_angle=args.contact_angle if given else default_of(DropletInputs, "contact_angle"))


def cmd_droplets(args) -> int:
    inputs = droplet_inputs_from_args(args)
    if args.view:
        report = run_view(inputs, frames=args.frames, out_dir=args.out, steps_per_frame=args.steps_per_frame)
        live = report["live"]
        if not args.quiet:
            print(f"live view: {live['frames']} frames, {live['steps_per_s_with_rendering'] or 0:.1f} steps/s with "
                  f"rendering ({live['steps_per_s_simulation']:.1f} simulation only), {live['drops']} drops"
                  + (f"; report: {Path(args.out) / 'report.json'}" if args.out else ""))
        return 0
    out_dir = Path(args.out or "out/droplets")
    report = run_droplets(inputs, out_dir, progress=ProgressPrinter(args.quiet))
    return finish(report, out_dir, args)

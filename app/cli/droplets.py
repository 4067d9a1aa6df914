"""`fabsim droplets SCENE ...`: the command-line front of sim/droplets/simulation.py (thesis ch. 2).

Kept out of cli.py so the droplet options live next to their pipeline; cli.py only
calls `add_droplets_command(sub)`.
"""
from __future__ import annotations

from pathlib import Path

from fabsim.app.cli.common import ProgressPrinter, add_common, finish
from fabsim.sim.droplets.simulation import DropletInputs, run_droplets, SCENES
from fabsim.sim.droplets.view import run_view


def add_droplets_command(sub) -> None:
    w = sub.add_parser("droplets", help="real-time water drops on surface meshes (thesis ch. 2)")
    w.add_argument("scene", choices=SCENES, help="scene (shrinking-sphere: the eq 2.4 verification)")
    add_common(w)
    w.add_argument("--frames", type=int, default=None, help="frames to simulate (scene default)")
    w.add_argument("--steps-per-frame", type=int, default=1, help="time steps per frame (1)")
    w.add_argument("--dt", type=float, default=1e-3, help="time step, s (0.001)")
    w.add_argument("--surface-tension", type=float, default=None, help="curvature-flow γ of eq 2.4, mm²/s (1)")
    w.add_argument("--contact-angle", type=float, default=None,
                   help="equilibrium contact angle, degrees (sessile 90; impact 30, lotus 180, rain 60, model 40)")
    w.add_argument("--receding-angle", type=float, default=None, help="θr of eq 2.8, degrees (contact angle)")
    w.add_argument("--advancing-angle", type=float, default=None, help="θa of eq 2.8, degrees (contact angle)")
    w.add_argument("--initial-angle", type=float, default=None, help="sessile start cap angle, degrees")
    w.add_argument("--contact-gain", type=float, default=None, help="α of eq 2.8, mm/s² per rad (1000 × radius)")
    w.add_argument("--edge-length", type=float, default=None, help="target edge length, mm (scene default)")
    w.add_argument("--radius", type=float, default=1.0, help="drop (equal-volume sphere) radius, mm (1)")
    w.add_argument("--gravity", type=float, default=None, help="|g| along -z, mm/s² (0 in the verification scenes)")
    w.add_argument("--damping", type=float, default=None, help="μ of eq 2.3, 1/s (scene default)")
    w.add_argument("--viscosity", type=float, default=0.05, help="η of eq 2.3, mm²/s (0.05)")
    w.add_argument("--friction", type=float, default=0.0, help="ε of eq 2.2 as a deceleration, mm/s² (0)")
    w.add_argument("--pin-speed", type=float, default=50.0,
                   help="hysteresis pins a contact point sliding slower than this, mm/s (50; inf: always)")
    w.add_argument("--volume-correction", default="global", choices=["none", "global", "local+global"])
    w.add_argument("--save-frames", action="store_true", help="write DIR/frames/00000.ply, ... (mm)")
    w.add_argument("--model", default=None, help="drop-on-model: closed mesh file (OBJ/PLY/STL/OFF/GLB)")
    w.add_argument("--units", default="mm", choices=["mm", "cm", "m", "in"], help="drop-on-model: units of the file")
    w.add_argument("--scale", type=float, default=1.0, help="drop-on-model: extra uniform scale of the model")
    w.add_argument("--drops", type=int, default=None, help="lotus-leaf/rain-on-glass/drop-on-model: number of drops")
    w.add_argument("--impact-speed", type=float, default=None, help="two-drops: speed of each drop; impact: fall speed, mm/s")
    w.add_argument("--tilt", type=float, default=None, help="lotus-leaf/rain-on-glass: plate tilt, degrees")
    w.add_argument("--column-radius", type=float, default=None, help="faucet: column radius, mm (0.3)")
    w.add_argument("--column-length", type=float, default=None, help="faucet: column length, mm (8)")
    w.add_argument("--stretch-rate", type=float, default=None,
                   help="faucet: stretching of the falling jet in its own frame, 1/s (15)")
    w.add_argument("--patch-weight", type=float, default=0.5,
                   help="edge-length weight in contact patches (Fig 2.10; <1 coarser), (0.5)")
    w.add_argument("--relaxation", type=float, default=0.5, help="tangential relaxation per step, 0..1 (0.5)")
    w.add_argument("--remesh", dest="remesh", action="store_true", default=None, help="force §2.4.1 remeshing on")
    w.add_argument("--no-remesh", dest="remesh", action="store_false", help="§2.4.1 remeshing off")
    w.add_argument("--no-split", dest="split", action="store_false", help="§2.4.2 pinch-off off")
    w.add_argument("--no-merge", dest="merge", action="store_false", help="§2.4.3 merging off")
    w.add_argument("--all-operators", action="store_true",
                   help="run what the scene does not need (benchmarks): merge tests on every pair of drops")
    w.add_argument("--no-support", dest="support", action="store_false",
                   help="no rigid support of resting drops (not a thesis operator)")
    w.add_argument("--no-check", dest="check_mesh", action="store_false",
                   help="skip the per-step manifold/inversion check (speed runs)")
    w.add_argument("--seed", type=int, default=0, help="random placement of drops (0)")
    w.add_argument("--preconditioner", default="ic", choices=["ic", "jacobi"],
                   help="curvature-flow CG preconditioner: ic (incomplete Cholesky, the thesis) or jacobi")
    w.add_argument("--view", action="store_true",
                   help="play the scene live in a VTK window (rain-on-glass: left-drag moves the wiper); "
                        "with --frames N it closes itself after N frames; --out DIR writes the live run's report.json")
    w.set_defaults(func=cmd_droplets)


def cmd_droplets(args) -> int:
    inputs = DropletInputs(
        scene=args.scene, frames=args.frames, steps_per_frame=args.steps_per_frame, dt=args.dt,
        surface_tension=args.surface_tension,
        contact_angle=args.contact_angle if args.contact_angle is not None else 90.0,
        contact_angle_given=args.contact_angle is not None,
        receding_angle=args.receding_angle, advancing_angle=args.advancing_angle,
        initial_angle=args.initial_angle, contact_gain=args.contact_gain, edge_length=args.edge_length,
        radius=args.radius, gravity=args.gravity, damping=args.damping, viscosity=args.viscosity,
        friction=args.friction, pin_speed=args.pin_speed, volume_correction=args.volume_correction, save_frames=args.save_frames,
        threads=args.threads, model=args.model, drops=args.drops, impact_speed=args.impact_speed,
        tilt_deg=args.tilt, column_radius=args.column_radius, column_length=args.column_length,
        stretch_rate=args.stretch_rate, model_units=args.units, model_scale=args.scale,
        patch_weight=args.patch_weight, relaxation=args.relaxation, remesh=args.remesh, split=args.split,
        merge=args.merge, support=args.support, check_mesh=args.check_mesh, seed=args.seed,
        preconditioner=args.preconditioner, all_operators=args.all_operators)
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

"""Inputs of the water-drops pipeline (thesis ch. 2, sim/droplets/simulation.py).

Units: mm, s, degrees. Each field's unit, valid range, help text and
command-line spelling are in its metadata (sim/options.py), which the CLI and
the GUI forms are built from. Fields whose default is None take their scene's
value from SCENE_DEFAULTS (sim/droplets/simulation.py: one place for each
scene's defaults); the command line shows those values in --help.
"""
from __future__ import annotations

from dataclasses import dataclass

from fabsim.sim.model_io import UNIT_SCALE_MM, UP_AXES, UP_DEFAULT_TEXT, UP_HELP
from fabsim.sim.options import NON_NEGATIVE, POSITIVE, POSITIVE_OR_INF, Range, at_least, base_cut_option, between, option

# The hysteresis pin (eq 2.8 band) holds a contact line at rest; a contact point already sliding
# faster than this [mm/s] is not stopped by it (contact_angle.cpp). A resting drop's line gains
# |g| dt ≈ 10 mm/s per step at dt = 1 ms before the pin zeroes it; rain-on-glass drops run at
# 100-400 mm/s, and stopping them dead undid up to 0.3 mm (two edges) of slide in one step. Rain-on-
# glass seeds 0-19 (12000 steps): 22 bad steps in 11 runs with the pin unlimited, 28 in 2 runs at
# 50 mm/s (20 and 100: 0 bad steps on seeds 0-8 as at 50).
PIN_SPEED_MM_S = 50.0
VOLUME_CORRECTIONS = ("none", "global", "local+global")
SCENE = "scene default"   # what --help says where SCENE_DEFAULTS gives the value

TIME = "time stepping"
FLOW = "curvature flow and contact (thesis §2.3)"
TOPOLOGY = "remeshing and topology (thesis §2.4)"
SCENES = "scenes"
NUMERICS = "numerics"


@dataclass
class DropletInputs:
    scene: str = option("sessile", help="scene (shrinking-sphere: the eq 2.4 verification)", group=SCENES)
    # the GUI's preview preset runs 40 frames: a look at the scene in seconds
    frames: int | None = option(None, range=at_least(1), default_text=SCENE, help="frames to simulate",
                                cli="--frames", group=TIME, preview=40)
    steps_per_frame: int = option(1, range=at_least(1), help="time steps per frame", cli="--steps-per-frame",
                                  group=TIME)
    dt: float = option(1e-3, unit="s", range=POSITIVE, help="time step", cli="--dt", group=TIME)
    surface_tension: float | None = option(None, unit="mm²/s", range=POSITIVE, default_text=SCENE,
                                           help="curvature-flow γ of eq 2.4", cli="--surface-tension", group=FLOW)
    # the sessile drop's angle; the other scenes have their own unless the user sets it (contact_angle_given)
    contact_angle: float = option(
        90.0, unit="degrees", range=between(0, 180), cli="--contact-angle", group=FLOW,
        default_text="sessile 90; impact 30, lotus 180, rain 60, model 40", help="equilibrium contact angle")
    contact_angle_given: bool = option(False, help="the user set --contact-angle (scenes with their own default)")
    receding_angle: float | None = option(None, unit="degrees", range=between(0, 180), default_text="contact angle",
                                          help="θr of eq 2.8", cli="--receding-angle", group=FLOW)
    advancing_angle: float | None = option(None, unit="degrees", range=between(0, 180), default_text="contact angle",
                                           help="θa of eq 2.8", cli="--advancing-angle", group=FLOW)
    initial_angle: float | None = option(None, unit="degrees",
                                         default_text="contact angle ± 25°", help="sessile start cap angle",
                                         cli="--initial-angle", group=SCENES)
    contact_gain: float | None = option(None, unit="mm/s² per rad", range=NON_NEGATIVE,
                                        default_text="1000 × radius", help="α of eq 2.8", cli="--contact-gain",
                                        group=FLOW)
    edge_length: float | None = option(None, unit="mm", range=POSITIVE, default_text=SCENE,
                                       help="target edge length (remeshing keeps edges in [h/2, 3h/2])",
                                       cli="--edge-length", group=TOPOLOGY)
    radius: float = option(1.0, unit="mm", range=POSITIVE, help="drop (equal-volume sphere) radius", cli="--radius",
                           group=SCENES)
    gravity: float | None = option(None, unit="mm/s²", range=NON_NEGATIVE, default_text=SCENE,
                                   help="|g| along -z", cli="--gravity", group=FLOW)
    damping: float | None = option(None, unit="1/s", range=Range(0.0, finite=False), default_text=SCENE, help="μ of eq 2.3",
                                   cli="--damping", group=FLOW)
    viscosity: float = option(0.05, unit="mm²/s", range=Range(0.0, finite=False), help="η of eq 2.3", cli="--viscosity",
                              group=FLOW)
    friction: float = option(0.0, unit="mm/s²", range=Range(0.0, finite=False), help="ε of eq 2.2 as a deceleration",
                             cli="--friction", group=FLOW)
    pin_speed: float = option(
        PIN_SPEED_MM_S, unit="mm/s", range=Range(0.0, finite=False), cli="--pin-speed", group=FLOW,
        help="hysteresis pins a contact point sliding slower than this, mm/s ({default}; inf: always)")
    volume_correction: str = option("global", choices=VOLUME_CORRECTIONS, help="volume correction after each step",
                                    cli="--volume-correction", group=FLOW)
    relaxation: float = option(0.5, range=between(0, 1), help="tangential relaxation per step, 0..1 ({default}; 0: off)",
                               cli="--relaxation", group=TOPOLOGY)
    remesh: bool | None = option(None, default_text=SCENE, help="§2.4.1 remeshing",
                                 group=TOPOLOGY)
    split: bool = option(True, help="§2.4.2 pinch-off off", cli="--no-split", group=TOPOLOGY)
    merge: bool = option(True, help="§2.4.3 merging off", cli="--no-merge", group=TOPOLOGY)
    support: bool = option(True, help="no rigid support of resting drops (not a thesis operator)", cli="--no-support",
                           group=TOPOLOGY)
    patch_weight: float = option(
        0.5, range=POSITIVE, cli="--patch-weight", group=TOPOLOGY,
        help="edge-length weight in contact patches ({default}; Fig 2.10: <1 coarser)")
    impact_speed: float | None = option(
        None, unit="mm/s", range=NON_NEGATIVE, default_text=SCENE, cli="--impact-speed", group=SCENES,
        help="two-drops: speed of each drop; impact: fall speed")
    drops: int | None = option(None, range=between(1, 2000), default_text=SCENE, cli="--drops", group=SCENES,
                               help="lotus-leaf/rain-on-glass/drop-on-model: number of drops")
    tilt_deg: float | None = option(None, unit="degrees", range=between(0, 90, hi_open=True), default_text=SCENE,
                                    help="lotus-leaf/rain-on-glass: plate tilt", cli="--tilt", group=SCENES)
    column_radius: float | None = option(None, unit="mm", range=POSITIVE_OR_INF, default_text=SCENE,
                                         help="faucet: column radius", cli="--column-radius", group=SCENES)
    column_length: float | None = option(None, unit="mm", range=POSITIVE_OR_INF, default_text=SCENE,
                                         help="faucet: column length", cli="--column-length", group=SCENES)
    stretch_rate: float | None = option(None, unit="1/s", range=NON_NEGATIVE, default_text=SCENE,
                                        help="faucet: stretching of the falling jet in its own frame",
                                        cli="--stretch-rate", group=SCENES)
    model: str | None = option(None, help="drop-on-model: closed mesh file (OBJ/PLY/STL/OFF/GLB)", cli="--model",
                               group=SCENES)
    model_units: str = option("mm", choices=tuple(UNIT_SCALE_MM), help="drop-on-model: units of the file",
                              cli="--units", group=SCENES)
    model_scale: float = option(1.0, range=POSITIVE, help="drop-on-model: extra uniform scale of the model",
                                cli="--scale", group=SCENES)
    model_up: str | None = option(None, choices=tuple(UP_AXES), default_text=UP_DEFAULT_TEXT, cli="--up",
                                  group=SCENES, help="drop-on-model: " + UP_HELP + " ({default})")
    model_base_cut: str = base_cut_option(SCENES, prefix="drop-on-model: ")
    seed: int = option(0, help="random placement of drops", cli="--seed", group=SCENES)
    preconditioner: str = option(
        "ic", choices=("ic", "jacobi"), cli="--preconditioner", group=NUMERICS,
        help="curvature-flow CG preconditioner: ic (incomplete Cholesky, the thesis) or jacobi ({default})")
    cg_tolerance: float = option(1e-8, help="curvature-flow CG relative tolerance", group=NUMERICS)
    cg_max_iterations: int = option(200, help="curvature-flow CG iterations", group=NUMERICS)
    check_mesh: bool = option(True, help="skip the per-step manifold/inversion check (speed runs)", cli="--no-check",
                              group=NUMERICS)
    save_frames: bool = option(False, help="write DIR/frames/00000.ply, ... (mm)", cli="--save-frames",
                               group=TIME)
    threads: int | None = option(None, default_text="all cores", help="cap the native threads (>= 1)")
    all_operators: bool = option(
        False, cli="--all-operators", group=NUMERICS,
        help="run what the scene does not need (benchmarks): merge tests on every pair of drops, boxes apart or not")


"""The GUI's runs, without Qt: what the window's worker thread calls for each job.

Each run calls the pipeline's own two steps, the ones its `run_*` composes for the
command line (simulate, then the pipeline's writer), so a GUI run folder holds
exactly what `fabsim thermoform / hydrograph / droplets ... --out DIR` writes for
the same inputs (the same file names, no subfolders but the command's own, the same
report.json), and the GUI's own files beside them (not listed in the report's
"files"):

    thermoforming     air_pockets_faces.npz, step_positions.npz, web_faces.npz
                      (scrubber.py: the step scrubber, the air-pocket and web colour maps);
                      vents_input.json (RUN_VENTS_FILE: the vents file the run read,
                      when it read one)
    hydrographics     none
    multi-immersion   face_region.npy (FACE_REGION_FILE: the dip that prints each face)
    drops             none
    direction choice  the GUI's own folder: report.json (the search's account, which
                      `hydrograph --auto-directions` puts in its report's
                      directions_choice) and face_region.npy

Every run: run(inputs, out_dir, progress, cancel) -> (report dict, extra), extra
being what the window needs from the result (see each run).
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from dataclasses import asdict

from fabsim.sim.base_cut import BASE_CUT_AUTO
from fabsim.sim.files import atomic_output_file
from fabsim.app.workbench.project import FACE_REGION_FILE, RUN_VENTS_FILE, MultiImmersionRun
from fabsim.app.workbench.scrubber import AIR_FILE, STEPS_FILE, WEB_FILE, write_run_extras
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets, write_droplet_outputs
from fabsim.sim.hydrographics.auto_directions import choose_directions
from fabsim.sim.hydrographics.inputs import MultiImmersionInputs
from fabsim.sim.hydrographics.multi_immersion import multi_immersion, write_multi_immersion_outputs
from fabsim.sim.hydrographics.inputs import HydrographInputs
from fabsim.sim.hydrographics.pipeline import hydrograph, write_hydrograph_outputs
from fabsim.sim.outputs import atomic_output_dir
from fabsim.sim.options import default_of
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.pipeline import thermoform, write_thermoform_outputs

# the GUI's own files beside a run's outputs (the module doc), by job kind
GUI_OWN_FILES = {"thermoforming": (AIR_FILE, STEPS_FILE, WEB_FILE, RUN_VENTS_FILE), "hydrographics": (),
                 "multi-immersion": (FACE_REGION_FILE,), "drops": ()}

# the single dip's settings a multi-immersion run takes, as `fabsim hydrograph --directions`
# passes them: shared by its fast and full dips (film) and of its full dips only (full)
MULTI_FILM_SETTINGS = ("film_size_mm", "film_frame", "dip_speed_mm_s", "travel_mm", "theta_max_deg")
MULTI_FULL_SETTINGS = ("stokes_stretch_limit", "youngs_modulus_mpa", "poisson", "density_kg_m3", "thickness_mm",
                       "dpi", "pixel_map", "track_spacing_mm", "depth_step_mm", "contour_edge_mm", "max_area_mm2",
                       "all_operators")


def multi_immersion_inputs(dip: HydrographInputs, directions: list, film_model: str,
                           source: str = "the GUI", rotate_deg: tuple = (0.0, 0.0, 0.0),
                           seam_cost_mm: float = default_of(MultiImmersionInputs, "seam_cost_mm"),
                           min_region_area_mm2: float = default_of(MultiImmersionInputs, "min_region_area_mm2"),
                           ) -> MultiImmersionInputs:
    """The multi-immersion run of `directions` (model frame, dip order) with the single
    dip's settings `dip` (its model, placement, film and full-run settings; its pose is
    each dip's own; rotate_deg the model's placement, as --rotate; the segmentation's
    seam_cost_mm and min_region_area_mm2, as --seam-cost/--min-region-area): the inputs `fabsim
    hydrograph --directions` builds from the same options, so the run and its report are
    the command line's."""
    d = asdict(dip)
    return MultiImmersionInputs(model_path=dip.model_path, directions=[list(map(float, v)) for v in directions],
                                texture_path=dip.texture_path, units=dip.units, scale=float(dip.scale), up=dip.up,
                                rotate_deg=tuple(rotate_deg), seam_cost_mm=float(seam_cost_mm),
                                min_region_area_mm2=float(min_region_area_mm2),
                                base_cut=dip.base_cut,
                                film_model=film_model, ink_thickness=dip.ink_thickness,
                                film_settings={k: d[k] for k in MULTI_FILM_SETTINGS},
                                full_settings={k: d[k] for k in MULTI_FULL_SETTINGS}, preview=dip.preview,
                                threads=dip.threads, directions_source=source)


def thermoforming_run(inputs: ThermoformInputs, out_dir, progress, cancel) -> tuple[dict, dict]:
    """run_thermoform's steps, keeping the per-step positions for the scrubber, then the
    GUI's own files. extra: {"vents_file": the vents file the run read, or None}."""
    result = thermoform(inputs, progress=progress, cancel=cancel, keep_step_positions=True)
    report = write_thermoform_outputs(result, out_dir, progress=progress)
    write_run_extras(result, out_dir)
    if inputs.vents_path:  # the project records the vents file this run read (its copy)
        shutil.copyfile(inputs.vents_path, Path(out_dir) / RUN_VENTS_FILE)
    return report, {"vents_file": inputs.vents_path}


def hydrographics_run(inputs: HydrographInputs, out_dir, progress, cancel) -> tuple[dict, None]:
    """run_hydrograph's steps (one dip); no extra."""
    return write_hydrograph_outputs(hydrograph(inputs, progress, cancel), out_dir, progress), None


def multi_immersion_run(inputs: MultiImmersionInputs, out_dir, progress, cancel) -> tuple[dict, MultiImmersionRun]:
    """run_multi_immersion's steps, then FACE_REGION_FILE: (F,) int64, the dip index
    that prints each model face (-1 none). extra: the project's MultiImmersionRun."""
    res = multi_immersion(inputs, progress, cancel)
    report = write_multi_immersion_outputs(res, out_dir, progress)
    _save_face_region(Path(out_dir) / FACE_REGION_FILE, res.segmentation.face_region)
    directions = [np.asarray(d, float).copy() for d in inputs.directions]
    return report, MultiImmersionRun(out_dir, report, directions, inputs.film_model,
                                     tuple(int(pr.k) for pr in res.prints))


def drops_run(inputs: DropletInputs, out_dir, progress, cancel) -> tuple[dict, tuple]:
    """run_droplets' steps. extra: (V (n,3) mm, F (m,3)) the final mesh."""
    res = droplets(inputs, progress, cancel)
    report = write_droplet_outputs(res, out_dir)
    return report, (np.asarray(res.V), np.asarray(res.F))


def direction_choice_run(model_path: str, n: int, candidates: int, units: str, scale: float, out_dir,
                         progress, cancel, base_cut: str = BASE_CUT_AUTO, frame=None):
    """n dipping directions and their order (sim/hydrographics/auto_directions), the
    search single-threaded without refinement (base_cut: the placement's; frame: the file's
    frame to the placed model's, the directions' frame); writes the GUI's own report.json and
    FACE_REGION_FILE atomically. Returns (report, the DirectionChoice of the search)."""
    choice = choose_directions(model_path, int(n), candidates=int(candidates), units=units, scale=scale,
                               refine=0, workers=1, progress=progress, cancel=cancel, base_cut=base_cut, frame=frame)
    with atomic_output_dir(out_dir) as tmp:
        (tmp / "report.json").write_text(json.dumps(choice.report, indent=2, default=str))
        with open(tmp / FACE_REGION_FILE, "wb") as fh:
            np.save(fh, np.asarray(choice.region, np.int64))
    return choice.report, choice


def _save_face_region(path: Path, face_region) -> None:
    """(F,) int64 .npy, written to a temporary name first and renamed into place."""
    with atomic_output_file(path, "run file") as tmp, open(tmp, "wb") as fh:
        np.save(fh, np.asarray(face_region, np.int64))

"""The GUI's document: a plain-Python `Project` with signals (no Qt here).

Views are thin: they read the project and call its methods; the project emits
`Signal`s when something changed. Everything here is testable without a screen.

The `.fabsim` file (one zip archive, written to a temporary file in the same
folder and renamed into place, so a crash during save never loses the previous
file):

    manifest.json        {"format": "fabsim-project", "version": 1, ...} (below)
    assets/model/...     the model file and what it references (OBJ: its MTL
                         files and their texture maps), copied as they were
    assets/texture/...   the texture override, when one was chosen
    assets/results/...   the last thermoforming run's outputs (report.json,
                         formed_sheet.ply, pattern.png, vents.json, ...)
    assets/hydrographics_results/...  the last single-dip hydrographics run's
                         outputs (report.json, pattern.png, pattern_cmyk.tif, ...)
    assets/direction_choice/...  the last automatic choice of directions
                         (report.json, face_region.npy)
    assets/multi_immersion/...  the last multi-immersion run's outputs
                         (report.json, pattern_K.png, pattern_K_cmyk.tif,
                         pose_K.json, segmentation.ply, and the GUI's
                         face_region.npy: (F,) int64, the dip index that
                         prints each model face, -1 none)

manifest.json keys:
    format, version         "fabsim-project", 1
    name                    project name (the file's stem when saved)
    workflow                "thermoforming" | "hydrographics" | "drops"
    model                   {"file": "assets/model/NAME", "original_path": ...,
                             "texture": "assets/texture/NAME" | null,
                             "original_texture": ..., "units": "mm",
                             "scale": 1.0, "rotate_deg": [rx, ry, rz],
                             "offset_mm": [dx, dy], "up": "y" | ... | null,
                             "base_cut": "auto" | "off" | "1.5"}
                            or null (up null or missing, as in older
                            projects: the file's own convention; base_cut
                            missing: auto)
    thermoform              the ThermoformInputs fields the user changed
                            (name -> value; units in the names); a file
                            (vents_path, icc_path) as its copy in the
                            project, "assets/inputs/<field>/NAME"
    vents                   [{"position_mm": [x, y, z]}, ...] (placed mold frame)
    directions              [[dx, dy, dz], ...] dipping directions (multi-immersion)
    hydrographics           the Hydrographics panel's inputs the user set: "dpi",
                            "film_model", "pose" [RX, RY, RZ, TX, TY, TZ], and
                            "pose_file": "assets/pose/NAME" (a calibration JSON,
                            copied into the project) | null, "original_pose_file"
    results                 {"folder": "assets/results", "files": [...],
                             "vents_file": "assets/results/vents_input.json" | null,
                             "vents_file_original": path | null} or null;
                            vents_file is the vents JSON the last run read
                            (ThermoformInputs.vents_path: the vent editor's
                            file of a vacuum check, or one set in All inputs),
                            copied beside the results; null when the run
                            placed its vents itself (or had none)
    hydrographics_results   {"folder": "assets/hydrographics_results",
                             "files": [...]} or null: the last single dip
                            (its pattern is what File > Print / Export PDF
                            give in the Hydrographics workflow; its
                            report.json is the Devices panel's dip report)
    multi_immersion         {"folder": "assets/multi_immersion", "files": [...],
                             "directions": [[dx, dy, dz], ...] the dips the
                             run used (in its order), "film_model": ...,
                             "patterns": [K, ...] the dips that got a
                             pattern_K.png, "face_region": "face_region.npy"}
                            or null; the regions are shown again only while
                            the project's directions are still these
    direction_choice        {"folder": "assets/direction_choice", "files": [...]
                             (report.json, face_region.npy), "directions": [...]
                             the chosen dips in order, "summary": the Directions
                             tab's text, "face_region": "face_region.npy"} or
                            null: the last "Choose automatically"
    saved_utc               ISO time of the save
"""
from __future__ import annotations

import json
import math
import os
import shutil
import time
import zipfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np
from fabsim.app.workbench.project_file import ProjectError, check_directory, inside, shown, unpack
from fabsim.sim import model_io
from fabsim.sim.files import atomic_output_file
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.options import default_of, pipeline_preset, preview_preset, value_problem
from fabsim.sim.thermoforming.inputs import ThermoformInputs
from fabsim.sim.thermoforming.mold_sdf import mold_bvh

FORMAT = "fabsim-project"
RUN_VENTS_FILE = "vents_input.json"   # the vents file a run read, copied into its results folder
FACE_REGION_FILE = "face_region.npy"  # the GUI's own file in a multi-immersion run folder
HYDRO_RESULTS = "assets/hydrographics_results"   # zip folders of the hydrographics runs' outputs
MULTI_RESULTS = "assets/multi_immersion"
CHOICE_RESULTS = "assets/direction_choice"
# ThermoformInputs fields naming a file of the user's (the vents JSON, the ICC profile): a project
# carries a copy under assets/inputs/<field>/ and its manifest names the copy, never a path on
# the disk it came from (one that did could pull any file into the next save)
SETTING_FILES = tuple(f.name for f in fields(ThermoformInputs)
                      if f.name.endswith("_path") and f.name not in ("mold_path", "texture_path"))
HYDRO_KEYS = ("dpi", "film_model", "pose", "pose_file")   # HydrographInputs fields the Hydrographics panel sets
# the Hydrographics panel's named presets: 'preview' (its start: a draft in seconds) and 'print' (the
# pipeline's own values); each sets the HydrographInputs fields with a preview value (Option.preview: dpi)
HYDRO_PRESETS = {"preview": preview_preset(HydrographInputs), "print": pipeline_preset(HydrographInputs)}
HYDRO_START_PRESET = "preview"


def hydro_defaults() -> dict:
    """The Hydrographics panel's inputs before the user sets any (HYDRO_KEYS): HydrographInputs'
    defaults with the start preset's values (HYDRO_START_PRESET: the 50 dpi preview)."""
    return {**{k: default_of(HydrographInputs, k) for k in HYDRO_KEYS}, **HYDRO_PRESETS[HYDRO_START_PRESET]}


def hydro_preset_of(settings: dict) -> str | None:
    """The name of the preset the panel's inputs `settings` ({key: value} over hydro_defaults()) match, or None."""
    h = {**hydro_defaults(), **settings}
    for name, preset in HYDRO_PRESETS.items():
        if all(h[k] == v for k, v in preset.items()):
            return name
    return None
VERSION = 1
WORKFLOWS = ("thermoforming", "hydrographics", "drops")


class Signal:
    """A minimal synchronous signal: connect(callable), emit(*args)."""

    def __init__(self) -> None:
        self._slots: list[Callable] = []

    def connect(self, slot: Callable) -> None:
        self._slots.append(slot)

    def disconnect(self, slot: Callable) -> None:
        self._slots = [s for s in self._slots if s is not slot]

    def emit(self, *args) -> None:
        for s in list(self._slots):
            s(*args)


@dataclass
class Placement:
    """Where the model sits (ThermoformInputs' units, scale, rotate_deg, offset_mm, up; the same defaults;
    up None: the file's own convention, model_io.default_up), and how an open, ragged base is cut (base_cut)."""
    units: str = default_of(ThermoformInputs, "units")
    scale: float = default_of(ThermoformInputs, "scale")
    rotate_deg: tuple = default_of(ThermoformInputs, "rotate_deg")
    offset_mm: tuple = default_of(ThermoformInputs, "offset_mm")
    up: str | None = default_of(ThermoformInputs, "up")
    base_cut: str = default_of(ThermoformInputs, "base_cut")

    def as_dict(self) -> dict:
        return {"units": self.units, "scale": float(self.scale), "rotate_deg": [float(v) for v in self.rotate_deg],
                "offset_mm": [float(v) for v in self.offset_mm], "up": self.up, "base_cut": self.base_cut}



@dataclass
class RegionResult:
    """A result that colours each model face by a dip: its folder (with FACE_REGION_FILE),
    its report and the dipping directions it was made for (unit vectors, model frame)."""
    folder: Path
    report: dict
    directions: list

    def face_region(self):
        """(F,) int64: the index of the dip that prints each model face (-1: none), or None
        (also for a file that is not such an array: it may come from someone's project file)."""
        f = Path(self.folder) / FACE_REGION_FILE
        if not f.is_file():
            return None
        try:  # mapped: a header claiming more than the file holds is an error, not an allocation
            a = np.load(f, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError):
            return None
        if a.ndim != 1 or a.dtype.kind not in "iu":
            return None
        return np.array(a, np.int64)

    def made_with(self, directions) -> bool:
        """True while `directions` are the ones this result was made for (its regions still apply)."""
        return len(directions) == len(self.directions) and all(
            np.allclose(np.asarray(a, float), np.asarray(b, float), atol=1e-9)
            for a, b in zip(directions, self.directions))


@dataclass
class MultiImmersionRun(RegionResult):
    """A finished multi-immersion run: sim/multi_immersion's files plus FACE_REGION_FILE,
    the directions in dip order, the film model and the dips K that got a pattern_K.png."""
    film_model: str = "stokes"
    patterns: tuple = ()

    def pattern_files(self) -> list:
        """[(K, pattern_K.png path)] of the dips whose pattern exists, in dip order."""
        return [(int(k), Path(self.folder) / f"pattern_{int(k)}.png") for k in self.patterns
                if (Path(self.folder) / f"pattern_{int(k)}.png").is_file()]


@dataclass
class DirectionChoice(RegionResult):
    """The last automatic choice of directions (sim/auto_directions): its report.json and
    FACE_REGION_FILE (the chosen dip that prints each face), the chosen directions and
    the Directions tab's summary of it."""
    summary: str = ""

def model_assets(path: str | Path) -> list[Path]:
    """The model file and the files the mesh reader takes with it (OBJ: its mtllib
    files and their map_* textures; glTF: its buffers and images), as absolute
    paths, where the reader finds them (sim.mold_io.external_files: e.g. a
    texture the .mtl names by a path that is not there, found by its bare file
    name next to the model)."""
    path = Path(os.path.abspath(path))
    return [path] + model_io.external_files(path)


class Project:
    """What the user is working on. Signals:

    changed()                 anything changed (dirty flag, title)
    model_changed()           the model or its placement changed (viewport reloads)
    vents_changed()           the vent list changed
    directions_changed()      the dipping directions changed
    results_changed()         a run finished (or results were loaded / cleared)
    hydro_results_changed()   a hydrographics or multi-immersion run finished
                              (or those results were loaded / cleared)
    settings_changed(name)    a simulation setting changed
    workflow_changed(name)
    """

    def __init__(self) -> None:
        self.changed = Signal()
        self.model_changed = Signal()
        self.vents_changed = Signal()
        self.directions_changed = Signal()
        self.results_changed = Signal()
        self.settings_changed = Signal()
        self.hydro_changed = Signal()
        self.hydro_results_changed = Signal()
        self.workflow_changed = Signal()
        self._reset()

    def _reset(self) -> None:
        self.path: Path | None = None
        self.name = "untitled"
        self.workflow = "thermoforming"
        self.model_path: str | None = None
        self.texture_path: str | None = None
        self.placement = Placement()
        self.mold = None                      # sim.mold_io.MoldMesh of the placed model (runtime)
        self.thermoform_settings: dict[str, Any] = {}
        self.vents: list[np.ndarray] = []
        self.directions: list[np.ndarray] = []
        self.hydro_settings: dict[str, Any] = {}  # HYDRO_KEYS the user set (dpi, film_model, pose, pose_file)
        self.results_dir: Path | None = None  # folder holding the last run's outputs
        self.report: dict | None = None
        self.results_vents_file: Path | None = None      # the vents JSON the last run read (in results_dir)
        self.results_vents_original: str | None = None   # where it was when the run read it
        self.hydro_results_dir: Path | None = None  # the last single-dip hydrographics run's outputs
        self.hydro_report: dict | None = None
        self.multi: MultiImmersionRun | None = None  # the last multi-immersion run
        self.direction_choice: DirectionChoice | None = None  # the last automatic choice of directions
        self.dirty = False
        self._workdir: Path | None = None     # where an opened project's assets live
        # an opened project's unpacked copy of a file -> where the file was when it was chosen:
        # the user sees, and a save records, the original; the runs read the copy
        self.originals: dict[str, str] = {}

    # ------------------------------------------------------------------ edits
    def _touch(self) -> None:
        self.dirty = True
        self.changed.emit()

    def set_workflow(self, name: str) -> None:
        if name not in WORKFLOWS:
            raise ValueError(f"unknown workflow {name!r}")
        if name != self.workflow:
            self.workflow = name
            self.workflow_changed.emit(name)
            self._touch()

    def load_model(self, path: str | None, texture: str | None = None, placement: Placement | None = None) -> None:
        """Load and validate a model (sim.mold_io.load_mold). On any InputError
        the project is left exactly as it was and the error propagates."""
        placement = placement or self.placement
        if path is None:
            raise ValueError("no model file")
        mold = model_io.load_mold(path, texture=texture, units=placement.units, scale=placement.scale,
                                 rotate_deg=placement.rotate_deg, offset_mm=placement.offset_mm,
                                 work_area_mm=float(self.setting("work_area_mm")), up=placement.up,
                                 base_cut_setting=placement.base_cut)
        same_model = str(path) == self.model_path   # a texture alone moves no vertex: the vents stay
        old_mold = self.mold
        self.model_path, self.texture_path, self.placement, self.mold = str(path), texture, placement, mold
        if not same_model:
            self.vents = []
            self.vents_changed.emit()
        elif self.vents and old_mold is not None:
            self.vents = _carry_points(old_mold, mold, self.vents)
            self.vents_changed.emit()
        self.clear_results()
        self.clear_hydro_results()
        self.model_changed.emit()
        self._touch()

    def set_placement(self, placement: Placement) -> None:
        self.load_model(self.model_path, self.texture_path, placement)

    def original_of(self, path: str | None) -> str | None:
        """Where `path` (the model or texture file) was when it was chosen: an opened
        project's copy names its original, any other path itself; None stays None."""
        return None if path is None else self.originals.get(str(path), str(path))

    def copy_of(self, shown: str | None) -> str | None:
        """The file to read for a path the user sees: this project's copy of an original
        it holds (the original may be gone), else `shown` itself; None stays None."""
        if shown is None:
            return None
        return next((copy for copy, orig in self.originals.items() if orig == shown), shown)

    def set_setting(self, name: str, value) -> None:
        if name not in {f.name for f in fields(ThermoformInputs)}:
            raise KeyError(name)
        default = getattr(ThermoformInputs(), name)
        if value == default:
            self.thermoform_settings.pop(name, None)
        else:
            self.thermoform_settings[name] = value
        self.settings_changed.emit(name)
        self._touch()

    def set_hydro_setting(self, name: str, value) -> None:
        """One of the Hydrographics panel's inputs (HYDRO_KEYS); pose_file: a path or None."""
        if name not in HYDRO_KEYS:
            raise KeyError(name)
        if self.hydro_settings.get(name) != value:
            self.hydro_settings[name] = value
            self.hydro_changed.emit()
            self._touch()

    def setting(self, name: str):
        return self.thermoform_settings.get(name, getattr(ThermoformInputs(), name))

    def hydro_setting(self, name: str):
        """One of the Hydrographics panel's inputs (HYDRO_KEYS): the user's, else hydro_defaults()'."""
        return self.hydro_settings.get(name, hydro_defaults()[name])

    # vents (positions in the placed mold's frame, mm)
    def insert_vent(self, index: int, position) -> None:
        self.vents.insert(index, np.asarray(position, float).copy())
        self._points_edited(self.vents_changed)

    def move_vent(self, index: int, position) -> None:
        self.vents[index] = np.asarray(position, float).copy()
        self._points_edited(self.vents_changed)

    def remove_vent(self, index: int) -> np.ndarray:
        p = self.vents.pop(index)
        self._points_edited(self.vents_changed)
        return p

    def _points_edited(self, changed: Signal) -> None:
        """A vent or a direction was added, moved or removed: its list's signal, then dirty."""
        changed.emit()
        self._touch()

    def vents_json_text(self) -> str:
        return json.dumps({"units": "mm", "vents": [{"position_mm": [float(c) for c in p]} for p in self.vents]},
                          indent=2)

    def write_vents_file(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(self.vents_json_text())
        return path

    # dipping directions (unit vectors, model frame)
    def insert_direction(self, index: int, d) -> None:
        self.directions.insert(index, _unit(d))
        self._points_edited(self.directions_changed)

    def set_direction(self, index: int, d) -> None:
        self.directions[index] = _unit(d)
        self._points_edited(self.directions_changed)

    def remove_direction(self, index: int) -> np.ndarray:
        d = self.directions.pop(index)
        self._points_edited(self.directions_changed)
        return d

    # results
    def set_results(self, folder: str | Path, report: dict, vents_original: str | None = None) -> None:
        """A finished run. vents_original: the vents file it read (its copy,
        RUN_VENTS_FILE, is expected in the folder), or None."""
        self.results_dir = Path(folder)
        self.report = report
        copy = self.results_dir / RUN_VENTS_FILE
        self.results_vents_file = copy if vents_original is not None and copy.is_file() else None
        self.results_vents_original = None if self.results_vents_file is None else str(vents_original)
        self.results_changed.emit()
        self._touch()

    def clear_results(self) -> None:
        if self.results_dir is not None or self.report is not None:
            self.results_dir = None
            self.report = None
            self.results_vents_file = self.results_vents_original = None
            self.results_changed.emit()

    def set_hydro_results(self, folder: str | Path, report: dict) -> None:
        """A finished single-dip hydrographics run (its output folder)."""
        self.hydro_results_dir, self.hydro_report = Path(folder), report
        self.hydro_results_changed.emit()
        self._touch()

    def set_multi_immersion(self, run: "MultiImmersionRun") -> None:
        """A finished multi-immersion run (FACE_REGION_FILE expected in its folder)."""
        self.multi = run
        self.hydro_results_changed.emit()
        self._touch()

    def set_direction_choice(self, choice: "DirectionChoice") -> None:
        """A finished automatic choice of directions (FACE_REGION_FILE expected in its folder)."""
        self.direction_choice = choice
        self.hydro_results_changed.emit()
        self._touch()

    def clear_hydro_results(self) -> None:
        if self.hydro_results_dir is not None or self.multi is not None or self.direction_choice is not None:
            self.hydro_results_dir = self.hydro_report = self.multi = self.direction_choice = None
            self.hydro_results_changed.emit()

    def thermoform_inputs(self, **overrides):
        """The pipeline's input record for this project (settings + overrides)."""
        kw = dict(self.thermoform_settings)
        kw.update(mold_path=self.model_path, texture_path=self.texture_path, units=self.placement.units,
                  scale=self.placement.scale, rotate_deg=tuple(self.placement.rotate_deg),
                  offset_mm=tuple(self.placement.offset_mm), up=self.placement.up, base_cut=self.placement.base_cut)
        kw.update(overrides)
        return ThermoformInputs(**kw)

    # ------------------------------------------------------------------ files
    def manifest(self, model_file: str | None, texture_file: str | None, results_files: list[str] | None,
                 pose_file: str | None = None, hydro_files: list[str] | None = None,
                 multi_files: list[str] | None = None, choice_files: list[str] | None = None,
                 setting_files: dict[str, str] | None = None) -> dict:
        hydro = {k: _plain(v) for k, v in self.hydro_settings.items() if k != "pose_file"}
        if self.hydro_settings.get("pose_file"):
            hydro["pose_file"] = pose_file
            hydro["original_pose_file"] = str(self.hydro_settings["pose_file"])
        model = None
        if self.model_path is not None:
            model = {"file": model_file, "original_path": self.original_of(self.model_path), "texture": texture_file,
                     "original_texture": self.original_of(self.texture_path), **self.placement.as_dict()}
        return {"format": FORMAT, "version": VERSION, "name": self.name, "workflow": self.workflow,
                "model": model, "thermoform": {**_plain(self.thermoform_settings), **(setting_files or {})},
                "vents": [{"position_mm": [float(c) for c in p]} for p in self.vents],
                "directions": [[float(c) for c in d] for d in self.directions],
                "hydrographics": hydro,
                "results": None if results_files is None else {
                    "folder": "assets/results", "files": results_files,
                    "vents_file": (f"assets/results/{RUN_VENTS_FILE}" if self.results_vents_file is not None
                                   and RUN_VENTS_FILE in results_files else None),
                    "vents_file_original": self.results_vents_original},
                "hydrographics_results": None if hydro_files is None else {"folder": HYDRO_RESULTS,
                                                                           "files": hydro_files},
                "multi_immersion": None if multi_files is None or self.multi is None else {
                    "folder": MULTI_RESULTS, "files": multi_files,
                    "directions": [[float(c) for c in d] for d in self.multi.directions],
                    "film_model": self.multi.film_model, "patterns": [int(k) for k in self.multi.patterns],
                    "face_region": FACE_REGION_FILE if FACE_REGION_FILE in multi_files else None},
                "direction_choice": None if choice_files is None or self.direction_choice is None else {
                    "folder": CHOICE_RESULTS, "files": choice_files,
                    "directions": [[float(c) for c in d] for d in self.direction_choice.directions],
                    "summary": self.direction_choice.summary,
                    "face_region": FACE_REGION_FILE if FACE_REGION_FILE in choice_files else None},
                "saved_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}

    def save(self, path: str | Path, as_autosave: bool = False) -> Path:
        """Write the project atomically (sim.files.atomic_output_file: temp file in the
        target's folder + rename; a link followed, the file's mode kept; an OSError is
        one InputError line). An autosave does not change the
        project's path, name or dirty flag."""
        path = Path(path)
        if path.suffix != ".fabsim":
            path = path.with_suffix(".fabsim")
        name = self.name if as_autosave else path.stem
        with atomic_output_file(path, "project file") as tmp:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                model_file = texture_file = None
                if self.model_path is not None:
                    files = model_assets(self.model_path)
                    base = files[0].parent
                    for f in files:
                        rel = f.relative_to(base) if f.is_relative_to(base) else Path(f.name)
                        z.write(f, f"assets/model/{rel.as_posix()}")
                    model_file = f"assets/model/{files[0].name}"
                    if self.texture_path is not None:
                        texture_file = f"assets/texture/{Path(self.texture_path).name}"
                        z.write(self.texture_path, texture_file)
                results_files = _zip_folder(z, self.results_dir, "assets/results")
                hydro_files = _zip_folder(z, self.hydro_results_dir, HYDRO_RESULTS)
                multi_files = None if self.multi is None else _zip_folder(z, self.multi.folder, MULTI_RESULTS)
                choice_files = (None if self.direction_choice is None
                                else _zip_folder(z, self.direction_choice.folder, CHOICE_RESULTS))
                setting_files = {}
                for key in SETTING_FILES:
                    f = self.thermoform_settings.get(key)
                    if f:
                        setting_files[key] = f"assets/inputs/{key}/{Path(f).name}"
                        z.write(f, setting_files[key])
                pose_file = None
                pf = self.hydro_settings.get("pose_file")
                if pf and Path(pf).is_file():
                    pose_file = f"assets/pose/{Path(pf).name}"
                    z.write(pf, pose_file)
                old_name, self.name = self.name, name
                try:
                    m = self.manifest(model_file, texture_file, results_files, pose_file, hydro_files, multi_files,
                                      choice_files, setting_files)
                finally:
                    self.name = old_name
                z.writestr("manifest.json", json.dumps(m, indent=2))
                z.writestr("README.txt", __doc__ or "")
                check_directory(z, path)  # a project this fabsim could not open again is not written
        if not as_autosave:
            self.path, self.name = path, path.stem
            self.dirty = False
            self.changed.emit()
        return path

    def open(self, path: str | Path) -> None:
        """Replace this project by the one in `path`. On any error the project
        stays as it was and ProjectError (or the model's InputError) propagates."""
        path = Path(path)
        m, work = _unpack(path)
        try:
            state = _read_state(m, work, path)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            shutil.rmtree(work, ignore_errors=True)
            what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
            raise ProjectError(f"{path}: manifest.json is malformed ({what})") from None
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
        # everything read: now replace the state
        previous = self._workdir
        self._reset()
        self.path, self.name = path, path.stem
        for name, value in state.items():
            setattr(self, name, value)
        self._workdir = work
        if previous is not None:
            shutil.rmtree(previous, ignore_errors=True)
        self._emit_all()

    def _emit_all(self) -> None:
        """Every signal: the whole project changed (opened, or new)."""
        self.workflow_changed.emit(self.workflow)
        for s in (self.model_changed, self.vents_changed, self.directions_changed, self.results_changed):
            s.emit()
        self.settings_changed.emit("*")
        self.hydro_changed.emit()
        self.hydro_results_changed.emit()
        self.changed.emit()

    def cleanup(self) -> None:
        """Remove the folder an opened project's assets were unpacked to."""
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def new(self) -> None:
        self.cleanup()
        self._reset()
        self._emit_all()

    def state(self) -> dict:
        """Everything the user would miss if lost (for comparing save/reopen)."""
        return {"workflow": self.workflow, "model": None if self.model_path is None else Path(self.model_path).name,
                "texture": None if self.texture_path is None else Path(self.texture_path).name,
                "placement": self.placement.as_dict(), "thermoform": _plain(self.thermoform_settings),
                "vents": [[round(float(c), 9) for c in p] for p in self.vents],
                "directions": [[round(float(c), 9) for c in d] for d in self.directions],
                "hydrographics": {k: (Path(v).read_text() if k == "pose_file" and v and Path(v).is_file()
                                      else _plain(v)) for k, v in self.hydro_settings.items()},
                "report_ok": None if self.report is None else self.report.get("ok"),
                "run_vents": None if self.results_vents_file is None else json.loads(
                    Path(self.results_vents_file).read_text()),
                "mold_vertices": None if self.mold is None else int(len(self.mold.vertices)),
                "hydro_report_ok": None if self.hydro_report is None else self.hydro_report.get("ok"),
                "hydro_files": _folder_files(self.hydro_results_dir),
                "multi_immersion": None if self.multi is None else {
                    "directions": [[round(float(c), 9) for c in d] for d in self.multi.directions],
                    "film_model": self.multi.film_model, "patterns": list(self.multi.patterns),
                    "files": _folder_files(self.multi.folder),
                    "face_region": None if self.multi.face_region() is None else self.multi.face_region().tolist()},
                "direction_choice": None if self.direction_choice is None else {
                    "directions": [[round(float(c), 9) for c in d] for d in self.direction_choice.directions],
                    "summary": self.direction_choice.summary, "files": _folder_files(self.direction_choice.folder)}}


def _unpack(path: Path) -> tuple[dict, Path]:
    """A .fabsim file's manifest (checked: format, version, before anything is unpacked) and a
    new temporary folder holding its assets/ (project_file.unpack: within its limits);
    ProjectError when it is not a project this fabsim reads, with nothing left behind."""
    def check(m: dict) -> None:
        if m.get("format") != FORMAT:
            raise ProjectError(f"{path}: not a fabsim project (format {shown(m.get('format'))})")
        v = m.get("version")
        if isinstance(v, bool) or not isinstance(v, int):
            raise ProjectError(f"{path}: manifest.json: version {shown(v)} is not a whole number")
        if v > VERSION:
            raise ProjectError(f"{path}: made by a newer fabsim (version {shown(v)}; this one reads up to {VERSION})")
        if v < 1:
            raise ProjectError(f"{path}: manifest.json: version {v} is not a project version (1..{VERSION})")

    return unpack(path, prefix=f"fabsim-{path.stem[:40]}-", check=check)


def _table(v, where: str) -> dict:
    """A manifest section that is a table of keys (null: an empty one)."""
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ValueError(f"{where}: {shown(v)} is not a table of keys")
    return v


def _items(v, where: str) -> list:
    """A manifest section that is a list (null: an empty one)."""
    if v is None:
        return []
    if not isinstance(v, list):
        raise ValueError(f"{where}: {shown(v)} is not a list")
    return v


def _text(v, where: str, optional: bool = True) -> str | None:
    if v is None and optional:
        return None
    if not isinstance(v, str):
        raise ValueError(f"{where}: {shown(v)} is not a text")
    return v


def _checked(cls, section: str, name: str, value):
    """A stored setting: field `name` of the input dataclass `cls` as its declaration
    allows (sim.options.value_problem: type, range, choices; the one definition the
    command line and the GUI's forms use too); a list as the field's tuple."""
    problem = value_problem(cls, name, value)
    if problem is not None:
        raise ValueError(f"{section}.{name}: {shown(value)} {problem}")
    return tuple(value) if isinstance(value, list) else value


def _read_state(m: dict, work: Path, path: Path) -> dict:
    """The Project attributes the manifest `m` gives (name -> value), its files in
    `work`; KeyError/ValueError for a malformed manifest, ProjectError
    (or the model's InputError) for a missing or unreadable model."""
    _text(m.get("name"), "name")
    thermo = _checked_thermoform(m.get("thermoform"))
    for key in SETTING_FILES:
        if thermo.get(key) is not None:
            copy = inside(work, thermo[key], f"thermoform.{key}")
            if not copy.is_file():
                raise ValueError(f"thermoform.{key}: {shown(thermo[key])} is not a file in the project")
            thermo[key] = str(copy)
    workflow = m.get("workflow", "thermoforming")
    if workflow not in WORKFLOWS:
        raise ValueError(f"workflow {shown(workflow)} is not one of {', '.join(WORKFLOWS)}")
    state = {"workflow": workflow, "thermoform_settings": thermo,
             "vents": [_vector3(_table(v, "vents")["position_mm"], "vents")
                       for v in _items(m.get("vents"), "vents")],
             "directions": [_vector3(d, "directions") for d in _items(m.get("directions"), "directions")],
             "hydro_settings": _read_hydro_settings(_table(m.get("hydrographics"), "hydrographics"), work)}
    work_area = thermo.get("work_area_mm", default_of(ThermoformInputs, "work_area_mm"))
    state.update(_read_model(m.get("model"), work, path, float(work_area)))
    state.update(_read_results(m, work))
    return state


def _read_hydro_settings(hy: dict, work: Path) -> dict:
    """The Hydrographics panel's inputs (HYDRO_KEYS, checked); pose_file: its copy in `work`."""
    out = {}
    for k, v in hy.items():
        if k == "original_pose_file":
            _text(v, "hydrographics.original_pose_file")
        elif k == "pose_file":
            if v is not None:
                out[k] = str(inside(work, v, "hydrographics.pose_file"))
        elif k in HYDRO_KEYS:
            out[k] = _checked(HydrographInputs, "hydrographics", k, v)
        else:
            raise ValueError(f"hydrographics.{k}: no such input")
    return out


def _read_model(model, work: Path, path: Path, work_area_mm: float) -> dict:
    """model_path, texture_path (in `work`), placement and the loaded mold of the manifest's model."""
    model = _table(model, "model")
    if not model:
        return {"model_path": None, "texture_path": None, "placement": Placement(), "mold": None, "originals": {}}
    original_model = _text(model.get("original_path"), "model.original_path")
    original_texture = _text(model.get("original_texture"), "model.original_texture")
    start = Placement()
    placement = Placement(*(_checked(ThermoformInputs, "model", k, model.get(k, getattr(start, k)))
                            for k in ("units", "scale", "rotate_deg", "offset_mm", "up", "base_cut")))
    if placement.up not in (None, *model_io.UP_AXES):   # (auto is a thermoforming run's choice, not a placement)
        raise ValueError(f"model.up: {shown(placement.up)} is not one of {', '.join(model_io.UP_AXES)}")
    model_path = str(inside(work, model["file"], "model.file"))
    texture_path = None if model.get("texture") is None else str(inside(work, model["texture"], "model.texture"))
    for key, f in (("file", model_path), ("texture", texture_path)):
        if f is not None and not Path(f).is_file():
            raise ProjectError(f"{path}: the model's {key} {shown(model[key])} is missing from the project")
    mold = model_io.load_mold(model_path, texture=texture_path, units=placement.units, scale=placement.scale,
                              rotate_deg=placement.rotate_deg, offset_mm=placement.offset_mm,
                              work_area_mm=work_area_mm, up=placement.up, base_cut_setting=placement.base_cut)
    originals = {copy: orig for copy, orig in ((model_path, original_model), (texture_path, original_texture))
                 if copy is not None and orig}
    return {"model_path": model_path, "texture_path": texture_path, "placement": placement, "mold": mold,
            "originals": originals}


def _run_section(m: dict, key: str, work: Path) -> tuple[dict, Path | None]:
    """A saved run's manifest section (checked: its folder inside the project, its file
    list) and that folder; ({}, None) when there is none."""
    sec = _table(m.get(key), key)
    if not sec:
        return {}, None
    folder = inside(work, sec.get("folder"), f"{key}.folder")
    for i, f in enumerate(_items(sec.get("files"), f"{key}.files")):
        _text(f, f"{key}.files[{i}]", optional=False)
    if sec.get("face_region") is not None and sec["face_region"] != FACE_REGION_FILE:
        raise ValueError(f"{key}.face_region: {shown(sec['face_region'])} is not {FACE_REGION_FILE}")
    return sec, folder


def _read_results(m: dict, work: Path) -> dict:
    """The saved runs: the thermoforming results (and the vents file that run read), the
    single dip, the multi-immersion run and the automatic choice of directions."""
    out = {"results_dir": None, "report": None, "results_vents_file": None, "results_vents_original": None,
           "hydro_results_dir": None, "hydro_report": None, "multi": None, "direction_choice": None}
    res, folder = _run_section(m, "results", work)
    if folder is not None:
        out["results_dir"], out["report"] = folder, _read_report(folder)
        original = _text(res.get("vents_file_original"), "results.vents_file_original")
        if res.get("vents_file") is not None:
            vents = inside(work, res["vents_file"], "results.vents_file")
            if vents.is_file():
                out["results_vents_file"], out["results_vents_original"] = vents, original
    _, folder = _run_section(m, "hydrographics_results", work)
    if folder is not None and folder.is_dir():
        out["hydro_results_dir"], out["hydro_report"] = folder, _read_report(folder)
    mi, folder = _run_section(m, "multi_immersion", work)
    if folder is not None:
        directions = [_vector3(d, "multi_immersion.directions")
                      for d in _items(mi.get("directions"), "multi_immersion.directions")]
        film = _checked(MultiImmersionInputs, "multi_immersion", "film_model", mi.get("film_model", "stokes"))
        patterns = _items(mi.get("patterns"), "multi_immersion.patterns")
        if not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k <= len(directions) for k in patterns):
            raise ValueError(f"multi_immersion.patterns: {shown(patterns)} are not dip numbers")
        if folder.is_dir():
            out["multi"] = MultiImmersionRun(folder, _read_report(folder) or {}, directions, film, tuple(patterns))
    dc, folder = _run_section(m, "direction_choice", work)
    if folder is not None:
        directions = [_vector3(d, "direction_choice.directions")
                      for d in _items(dc.get("directions"), "direction_choice.directions")]
        summary = _text(dc.get("summary", ""), "direction_choice.summary", optional=False)
        if folder.is_dir():
            out["direction_choice"] = DirectionChoice(folder, _read_report(folder) or {}, directions, summary)
    return out


def _unit(d) -> np.ndarray:
    """A direction (3,) scaled to length 1 (a zero vector stays zero)."""
    d = np.asarray(d, float)
    return d / max(np.linalg.norm(d), 1e-12)


def _vector3(v, where: str) -> np.ndarray:
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                          and math.isfinite(x) for x in v)):
        raise ValueError(f"{where}: {shown(v)} is not three numbers")
    return np.asarray(v, float)


def _checked_thermoform(d) -> dict:
    """The manifest's thermoform settings, each a ThermoformInputs field as its declaration
    allows (_checked); ValueError naming the first that is not."""
    names = {f.name for f in fields(ThermoformInputs)}
    out = {}
    for k, v in _table(d, "thermoform").items():
        if k not in names:
            raise ValueError(f"thermoform.{k}: no such input")
        out[k] = _checked(ThermoformInputs, "thermoform", k, v)
    return out


def _zip_folder(z, folder, prefix: str) -> list[str] | None:
    """Write the files of `folder` (not recursive) into zip `z` under `prefix`; their names, or None."""
    if folder is None or not Path(folder).is_dir():
        return None
    names = []
    for f in sorted(Path(folder).iterdir()):
        if f.is_file():
            z.write(f, f"{prefix}/{f.name}")
            names.append(f.name)
    return names


def _folder_files(folder) -> dict | None:
    """{name: size} of a results folder's files (for comparing save/reopen)."""
    if folder is None or not Path(folder).is_dir():
        return None
    return {f.name: f.stat().st_size for f in sorted(Path(folder).iterdir()) if f.is_file()}


def _read_report(folder: Path) -> dict | None:
    """A run's report.json, or None when there is none or it is not a JSON table (the
    results are shown without it; a project file's report may be anything)."""
    rp = Path(folder) / "report.json"
    try:
        report = json.loads(rp.read_bytes().decode("utf-8")) if rp.is_file() else None
    except (OSError, ValueError, RecursionError):
        return None
    return report if isinstance(report, dict) else None


def _carry_points(old_mold, new_mold, points):
    """Points on the old placement's surface, carried to the new placement by
    the face and barycentric coordinates of their closest point on the model's
    own faces (the same file loads to the same faces whatever the placement;
    only the cap of an open base, on the bed, is triangulated anew)."""
    fo = old_mold.faces[~old_mold.capped_faces]
    fn = new_mold.faces[~new_mold.capped_faces]
    if fo.shape != fn.shape or not np.array_equal(fo, fn) or len(old_mold.vertices) != len(new_mold.vertices):
        return []

    bvh = mold_bvh(old_mold.vertices, np.ascontiguousarray(fo))
    _, face, bary, _ = (np.asarray(a) for a in bvh.closest_points(np.ascontiguousarray(points, dtype=np.float64)))
    tri = new_mold.vertices[fn[face]]
    return [p.copy() for p in np.einsum("kc,kcd->kd", bary, tri)]


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v

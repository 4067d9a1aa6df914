"""Dockable panels. Each is thin: it shows the project and calls the window's
actions (which make undoable edits or start workers). No physics here."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog, QFormLayout, QGroupBox,
                               QHBoxLayout, QLabel, QLineEdit, QListWidget, QPlainTextEdit, QPushButton,
                               QSpinBox, QVBoxLayout, QWidget)

from fabsim.app.workbench.project import HYDRO_KEYS, HYDRO_PRESETS, hydro_preset_of, Placement
from fabsim.app.gui.viewport import REGION_COLOURS
from fabsim.app.gui.drops_live import DropsLive
from fabsim.sim.appearance_images import DELTA_E_MAP_MAX, delta_e_rgb, stats_line
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import SCENE_DEFAULTS
from fabsim.sim.hydrographics.auto_directions import SPIRAL_COUNT
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.base_cut import BASE_CUT_AUTO, BASE_CUT_OFF
from fabsim.sim.model_io import UP_AXES, UP_DEFAULT_TEXT, UP_HELP
from fabsim.sim.options import Range, default_of, field_type, help_text, meta, preview_preset, value_problem
from fabsim.sim.thermoforming.inputs import ThermoformInputs

MESH_FILTER = "Meshes (*.obj *.ply *.stl *.off *.glb *.gltf);;All files (*)"
IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.tif *.tiff *.bmp);;All files (*)"


def spin(lo, hi, val, step=1.0, decimals=2, suffix=""):
    s = QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    s.setSingleStep(step)
    s.setValue(val)
    if suffix:
        s.setSuffix(suffix)
    return s


def unit_suffix(unit: str) -> str:
    """A spin box suffix for an option's unit ('°' bare, others after a space; none for a pure number)."""
    unit = "°" if unit == "degrees" else unit
    return unit if unit in ("", "°") else f" {unit}"


def option_spin(cls, name: str, step: float, decimals: int = 2, ceiling: float = 1e6):
    """A spin box for field `name` of input dataclass `cls` (sim/options.py): its range from the
    field's metadata (an open end one step inside, an unbounded end at ±ceiling), its unit as
    suffix, its help as tooltip, its default as value; a QSpinBox for an int field."""
    opt = meta(cls, name)
    r = opt.range or Range(finite=False)
    is_int = field_type(cls, name) is int
    tiny = 1 if is_int else 10.0 ** -decimals
    lo = max(r.lo + (tiny if r.lo_open else 0.0), -ceiling)
    hi = min(r.hi - (tiny if r.hi_open else 0.0), ceiling)
    if is_int:
        s = QSpinBox()
        s.setRange(int(lo), int(hi))
        s.setSingleStep(max(1, int(step)))
    else:
        s = spin(lo, hi, lo, step, decimals, unit_suffix(opt.unit))
    if is_int and opt.unit:
        s.setSuffix(unit_suffix(opt.unit))
    s.setToolTip(option_tooltip(cls, name))
    d = default_of(cls, name)
    if isinstance(d, (int, float)) and not isinstance(d, bool):
        s.setValue(int(d) if is_int else float(d))
    return s


def option_tooltip(cls, name: str) -> str:
    """What field `name` of `cls` is, its default and its valid range, for a form's tooltip."""
    opt = meta(cls, name)
    d = default_of(cls, name)
    if isinstance(d, bool):  # a flag: its help says what the command-line flag does
        return f"{opt.cli}: {opt.help}" if opt.cli else opt.help
    tip = help_text(cls, name, show_default=d is not None or opt.default_text is not None)
    if opt.range is not None:
        tip += f"; valid: {opt.range.text()}"
    return f"{tip} [{opt.cli}]" if opt.cli else tip


def path_row(edit: QLineEdit, browse) -> QHBoxLayout:
    """A path field with its "…" button (browse: called on click), for a form row."""
    b = QPushButton("…")
    b.clicked.connect(browse)
    row = QHBoxLayout()
    row.addWidget(edit)
    row.addWidget(b)
    return row


def size_text(v, unit: str = "") -> str:
    """[w, h] (or one number) as '210.0 × 297.2' + unit for summaries (pixels as integers)."""
    if v is None:
        return "?"
    px = unit.strip() == "px"
    if isinstance(v, (list, tuple)):
        return " × ".join(f"{float(x):.0f}" if px else f"{float(x):.1f}" for x in v) + unit
    return (f"{float(v):.0f}" if px else f"{float(v):.1f}") + unit


SMALL_MODEL_MM = 10.0   # a placed model smaller than this across was most likely given in other units


def mold_findings(mold, work_area_mm: float = default_of(ThermoformInputs, "work_area_mm")) -> str:
    """The mesh check's findings as text (what load_mold did and noticed)."""
    if mold is None:
        return "no model loaded"
    ext = mold.vertices.max(0) - mold.vertices.min(0)
    lines = []
    if float(ext.max()) < SMALL_MODEL_MM:
        lines.append(f"⚠ only {float(ext.max()):.2g} mm across in a {work_area_mm:.0f} mm work area: are its units "
                     f"right? (set Units or Scale, then Apply placement)")
    lines += [f"source: {Path(mold.source).name}",
             f"{len(mold.vertices)} vertices, {len(mold.faces)} faces",
             f"extent: {ext[0]:.1f} × {ext[1]:.1f} × {ext[2]:.1f} mm (placed on the bed, centred)",
             f"colour: {mold.colour_source}",
             f"genus: {mold.genus}" + ("  ⚠ the thesis' method assumes genus 0" if mold.genus else ""),
             f"open base loops capped: {mold.open_base_loops}"]
    if mold.base_cut_mm is not None:
        lines.append(f"open base cut flat: {mold.base_cut_mm:.2f} mm removed (the orange plane)")
    if mold.degenerate_faces_removed:
        lines.append(f"degenerate faces removed: {mold.degenerate_faces_removed}")
    lines += [f"note: {n}" for n in mold.notes]
    return "\n".join(lines)


class ImportPanel(QWidget):
    """Model import: mesh, texture, units/scale, placement, mesh-check findings."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        form = QFormLayout()
        self.model_edit = QLineEdit()
        form.addRow("Model", path_row(self.model_edit, self._browse_model))
        self.texture_edit = QLineEdit()
        self.texture_edit.setPlaceholderText("(the model's own texture)")
        self.texture_edit.setToolTip(option_tooltip(ThermoformInputs, "texture_path"))
        form.addRow("Texture", path_row(self.texture_edit, self._browse_texture))
        # a texture the user chose or typed since the field last showed the project's goes
        # with the next model loaded; the one left in the field from the previous model does not
        self.texture_chosen = False
        self.texture_edit.textEdited.connect(self._texture_typed)
        self.units = QComboBox()
        self.units.addItems(list(meta(ThermoformInputs, "units").choices))
        self.units.setCurrentText(default_of(ThermoformInputs, "units"))
        self.units.setToolTip(option_tooltip(ThermoformInputs, "units"))
        form.addRow("Units", self.units)
        self.scale = option_spin(ThermoformInputs, "scale", 0.1, 4, ceiling=1e5)
        form.addRow("Scale", self.scale)
        # the model's placement: --up, then --rotate RX,RY,RZ and --offset DX,DY, as on the command line
        self.up = QComboBox()
        self.up.addItem(f"file's own ({UP_DEFAULT_TEXT})", None)
        for axis in UP_AXES:
            self.up.addItem(axis, axis)
        self.up.setToolTip(f"{UP_HELP}; the tilt below applies after it")
        # a choice places the model at once (one undoable step), so it shows before anything runs
        self.up.activated.connect(lambda _i: self.apply_placement())
        form.addRow("Up axis", self.up)
        # --base-cut: auto, off, or a height typed in mm
        self.base_cut = QComboBox()
        self.base_cut.setEditable(True)
        self.base_cut.addItems([BASE_CUT_AUTO, BASE_CUT_OFF])
        self.base_cut.setCurrentText(default_of(ThermoformInputs, "base_cut"))
        self.base_cut.setToolTip(option_tooltip(ThermoformInputs, "base_cut"))
        self.base_cut.activated.connect(lambda _i: self.apply_placement())
        form.addRow("Base cut", self.base_cut)
        self.rot = [spin(-360, 360, v, 5, 1, "°") for v in default_of(ThermoformInputs, "rotate_deg")]
        row = QHBoxLayout()
        for s in self.rot:
            s.setToolTip(option_tooltip(ThermoformInputs, "rotate_deg"))
            row.addWidget(s)
        form.addRow("Rotate X,Y,Z", row)
        self.off = [spin(-200, 200, v, 1, 1, " mm") for v in default_of(ThermoformInputs, "offset_mm")]
        row = QHBoxLayout()
        for s in self.off:
            s.setToolTip(option_tooltip(ThermoformInputs, "offset_mm"))
            row.addWidget(s)
        form.addRow("Offset X,Y", row)
        lay.addLayout(form)
        row = QHBoxLayout()
        self.load_button = QPushButton("Load model")
        self.load_button.clicked.connect(self.load_clicked)
        self.place_button = QPushButton("Apply placement")
        self.place_button.clicked.connect(self.apply_placement)
        row.addWidget(self.load_button)
        row.addWidget(self.place_button)
        lay.addLayout(row)
        lay.addWidget(QLabel("Mesh check"))
        self.findings = QPlainTextEdit()
        self.findings.setReadOnly(True)
        lay.addWidget(self.findings, 1)
        window.project.model_changed.connect(self.refresh)
        self.refresh()

    def placement(self) -> Placement:
        return Placement(self.units.currentText(), self.scale.value(), tuple(s.value() for s in self.rot),
                         tuple(s.value() for s in self.off), self.up.currentData(), self.base_cut.currentText())

    def refresh(self):
        p = self.w.project
        self.model_edit.setText(p.original_of(p.model_path) or "")   # an opened project's: the original
        self.texture_edit.setText(p.original_of(p.texture_path) or "")
        self.texture_chosen = False
        pl = p.placement
        self.units.setCurrentText(pl.units)
        self.scale.setValue(pl.scale)
        self.up.setCurrentIndex(max(0, self.up.findData(pl.up)))
        self.base_cut.setCurrentText(pl.base_cut)
        for s, v in zip(self.rot, pl.rotate_deg):
            s.setValue(v)
        for s, v in zip(self.off, pl.offset_mm):
            s.setValue(v)
        self.findings.setPlainText(mold_findings(p.mold, float(p.setting("work_area_mm"))))

    def texture(self) -> str | None:
        """The texture field's file to read (an opened project's copy of the original
        it shows), None when empty (the model's own texture)."""
        return self.w.project.copy_of(self.texture_edit.text().strip() or None)

    def _texture_typed(self, _text: str) -> None:
        self.texture_chosen = True

    def _browse_model(self):
        f, _ = QFileDialog.getOpenFileName(self, "Import model", "", MESH_FILTER)
        if f:
            self.model_edit.setText(f)
            self.load_clicked()

    def _browse_texture(self):
        """The file dialog opens in the model's folder (its texture is usually beside it)."""
        model = Path(self.model_edit.text().strip())
        start = str(model.parent) if model.parent.is_dir() and str(model) != "." else ""
        f, _ = QFileDialog.getOpenFileName(self, "Texture", start, IMAGE_FILTER)
        if f:
            self.texture_edit.setText(f)
            self.texture_chosen = True

    def load_clicked(self):
        """Load the Model field's file; another model than the loaded one takes the Texture
        field only when the user chose it since (else its own texture, and the log says so)."""
        p = self.w.project
        model = p.copy_of(self.model_edit.text().strip())
        tex = self.texture()
        if model != p.model_path and tex is not None and tex == p.texture_path and not self.texture_chosen:
            self.w.log(f"texture {p.original_of(tex)} was the previous model's: not used for {model} "
                       "(it has its own texture; choose another with Texture …)")
            tex = None
        self.w.import_model(model, tex, self.placement())

    def apply_placement(self):
        self.w.change_placement(self.placement(), self.texture())


SETTINGS = [  # (ThermoformInputs field, label, step, decimals, bound where its range is open); the
    # range, unit, tooltip and default come from the field's metadata (sim/thermoforming/inputs.py)
    ("max_area_mm2", "Max triangle area", 1, 2, 100),
    ("thickness_mm", "Sheet thickness h0", 0.1, 2, 10),
    ("youngs_modulus_mpa", "Young's modulus", 0.1, 3, 1000),
    ("yield_stress_pa", "Yield stress σ0", 10, 1, 1e6),
    ("hardening_pa", "Hardening K", 100, 1, 1e7),
    ("friction", "Friction μ", 0.1, 2, 5),
    ("pressure_steps", "Pressure steps", 1, 0, 1000),
    ("hold_steps", "Hold steps", 1, 0, 1000),
    ("sdf_voxel_mm", "SDF voxel", 0.25, 2, 10),
    ("dpi", "Print DPI", 25, 0, 2400),
]


class ThermoformPanel(QWidget):
    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        form = QFormLayout()
        self.edits = {}
        for name, label, step, dec, bound in SETTINGS:
            s = option_spin(ThermoformInputs, name, step, dec, ceiling=bound)
            is_int = isinstance(s, QSpinBox)
            s.setKeyboardTracking(False)
            s.valueChanged.connect(lambda v, n=name, i=is_int: self._changed(n, int(v) if i else float(v)))
            form.addRow(label, s)
            self.edits[name] = s
        self.preview_box = QCheckBox("Render preview.png")
        self.preview_box.setToolTip(option_tooltip(ThermoformInputs, "preview"))
        self.preview_box.toggled.connect(lambda on: self._changed("preview", bool(on)))
        form.addRow(self.preview_box)
        lay.addLayout(form)
        row = QHBoxLayout()
        self.run_button = QPushButton("Run thermoforming (F5)")
        self.run_button.clicked.connect(lambda: self.w.run_thermoforming())
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.clicked.connect(self.w.cancel_job)
        self.cancel_button.setEnabled(False)
        row.addWidget(self.run_button)
        row.addWidget(self.cancel_button)
        lay.addLayout(row)
        g = QGroupBox("Colour map on the formed sheet")
        gl = QHBoxLayout(g)
        self.field = QComboBox()
        self.field.addItem("Area stretch", "area_stretch")
        self.field.addItem("Thickness", "thickness_mm")
        self.field.addItem("Attached", "attached")
        self.field.addItem("Air pockets", "air_pocket")
        self.field.addItem("Trapped air", "trapped_air")
        self.field.addItem("Web (height)", "web")
        self.field.currentIndexChanged.connect(lambda i: self.w.viewport.set_field(self.field.itemData(i)))
        self.show_sheet = QCheckBox("show sheet")
        self.show_sheet.setChecked(True)
        self.show_sheet.toggled.connect(lambda on: self.w.viewport.set_sheet_visible(on))
        gl.addWidget(self.field)
        gl.addWidget(self.show_sheet)
        lay.addWidget(g)
        self.show_undercut = QCheckBox("Undercut on the mold (red: a sheet from above cannot reach it)")
        self.show_undercut.toggled.connect(lambda on: self.w.show_undercut(on))
        lay.addWidget(self.show_undercut)
        self.summary = QLabel("")
        self.summary.setWordWrap(True)
        self.summary.setTextInteractionFlags(Qt.TextSelectableByMouse)
        lay.addWidget(self.summary)
        lay.addStretch(1)
        self._syncing = False
        window.project.settings_changed.connect(lambda n: self.refresh())
        window.project.results_changed.connect(self.refresh)
        self.refresh()

    def _changed(self, name, value):
        if not self._syncing and value != self.w.project.setting(name):
            self.w.set_setting(name, value)

    def refresh(self):
        self._syncing = True
        try:
            for name, s in self.edits.items():
                s.setValue(self.w.project.setting(name))
            self.preview_box.setChecked(bool(self.w.project.setting("preview")))
        finally:
            self._syncing = False
        r = self.w.project.report
        if r is None:
            self.summary.setText("no results yet")
        else:
            sh = r.get("sheet", {})
            st = sh.get("area_stretch", {})
            th = sh.get("thickness_mm", {})
            pat = r.get("pattern", {})
            txt = (f"{'done' if r.get('ok') else 'failed'} in {r.get('timings_s', {}).get('total', 0):.1f} s, "
                   f"{len(r.get('steps', []))} steps; attached {100 * sh.get('attached_fraction', 0):.0f} %; "
                   f"stretch {st.get('min', 0):.2f}–{st.get('max', 0):.2f}; thickness "
                   f"{th.get('min', 0):.2f}–{th.get('max', 0):.2f} mm")
            if pat:
                txt += f"; pattern {size_text(pat.get('physical_size_mm'), ' mm')} at {pat.get('dpi')} dpi"
            txt += maps_text(r)
            for wmsg in r.get("warnings", [])[:3]:
                txt += f"\n⚠ {wmsg}"
            self.summary.setText(txt)

    def set_running(self, running: bool):
        self.run_button.setEnabled(not running)
        self.cancel_button.setEnabled(running)


def maps_text(report: dict) -> str:
    """The undercut and web figures of a thermoforming report, as '; undercut … ; web …'
    ('' when the report has neither)."""
    txt = ""
    u = report.get("undercut")
    if u:
        txt += f"; undercut {u['area_mm2']:.0f} mm² ({u['percent_of_surface']:.1f} % of the mold above the bed)"
    w = report.get("web")
    if w:
        txt += (f"; web {w['area_mm2']:.0f} mm², up to {w['height_max_mm']:.1f} mm above the bed"
                if w.get("area_mm2") else "; no web")
    return txt


PLACEMENT_FIELDS = {"mold_path", "texture_path", "units", "scale", "up", "base_cut", "rotate_deg", "offset_mm"}


def parse_setting(text: str, default):
    """A table cell's text as the type of the field's default (None allowed)."""
    t = text.strip()
    if t.lower() in ("", "none", "default"):
        return None
    if isinstance(default, bool):
        if t.lower() in ("true", "yes", "on", "1"):
            return True
        if t.lower() in ("false", "no", "off", "0"):
            return False
        raise ValueError(f"expected true or false, got {t!r}")
    if isinstance(default, int):
        return int(t)
    if isinstance(default, float):
        return float(t)
    if default is None:  # optional number (pressure, sheet size, clamp start) or path (ICC, vents)
        try:
            return float(t)
        except ValueError:
            return t
    if isinstance(default, tuple):
        return tuple(float(v) for v in t.strip("()[]").split(","))
    return t


class AllSettingsPanel(QWidget):
    """Every ThermoformInputs field (sim/thermoforming/inputs.py) as an editable
    table: name, value (the default shown until changed). Edits are undoable;
    each value is checked against its field's declaration when typed (sim.options.value_problem),
    the whole set by ThermoformInputs.validate() when a run starts."""

    def __init__(self, window):
        from dataclasses import fields as dc_fields

        from PySide6.QtWidgets import QHeaderView, QTableWidget, QTableWidgetItem

        super().__init__()
        self.w = window
        self._item = QTableWidgetItem
        defaults = ThermoformInputs()
        self.names = [f.name for f in dc_fields(ThermoformInputs) if f.name not in PLACEMENT_FIELDS]
        self.defaults = {n: getattr(defaults, n) for n in self.names}
        lay = QVBoxLayout(self)
        self.table = QTableWidget(len(self.names), 2)
        self.table.setHorizontalHeaderLabels(["input", "value"])
        self.table.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeToContents)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.verticalHeader().hide()
        self.table.setMinimumWidth(120)
        lay.addWidget(self.table)
        self._syncing = False
        self.table.itemChanged.connect(self._edited)
        window.project.settings_changed.connect(lambda n: self.refresh())
        self.refresh()

    def sizeHint(self):
        from PySide6.QtCore import QSize

        return QSize(280, 400)  # the table scrolls; it must not widen the workflow dock

    def refresh(self):
        self._syncing = True
        try:
            for r, n in enumerate(self.names):
                name = self._item(n)
                name.setFlags(Qt.ItemIsEnabled)
                name.setToolTip(option_tooltip(ThermoformInputs, n))
                v = self.w.project.setting(n)
                cell = self._item("none" if v is None else str(v))
                if n in self.w.project.thermoform_settings:
                    f = cell.font()
                    f.setBold(True)
                    cell.setFont(f)
                self.table.setItem(r, 0, name)
                self.table.setItem(r, 1, cell)
        finally:
            self._syncing = False

    def _edited(self, item):
        if self._syncing or item.column() != 1:
            return
        n = self.names[item.row()]
        try:
            v = parse_setting(item.text(), self.defaults[n])
        except ValueError as exc:
            self.w.show_message("Bad value", f"{n}: {exc}")
            self.refresh()
            return
        # the field's own declaration (what a project file is checked against when opened):
        # a value it refuses would make the saved project one that cannot be opened again
        problem = value_problem(ThermoformInputs, n, list(v) if isinstance(v, tuple) else v)
        if problem is not None:
            self.w.show_message("Bad value", f"{n}: {item.text().strip()!r} {problem}")
            self.refresh()
            return
        if v != self.w.project.setting(n):
            self.w.set_setting(n, v)
        else:
            self.refresh()


class DirectionsPanel(QWidget):
    """Multi-immersion dipping directions (arrows in the viewport). The
    multi-immersion pipeline does not exist yet in fabsim.sim: the directions
    are kept in the project for it."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        note = QLabel("Multi-immersion: the directions are kept in the project; \"Choose automatically\" picks "
                      "them and colours each face by the dip that prints it (sim/hydrographics/auto_directions.py).")
        note.setWordWrap(True)
        lay.addWidget(note)
        self.edit_mode = QPushButton("Edit in the viewport")
        self.edit_mode.setToolTip("Click the model to add a direction (the arrow points from there to its centre); "
                                  "drag to turn the selected one")
        self.edit_mode.setCheckable(True)
        self.edit_mode.toggled.connect(window.viewport.set_direction_mode)
        lay.addWidget(self.edit_mode)
        self.list = QListWidget()
        self.list.currentRowChanged.connect(self._row)
        lay.addWidget(self.list, 1)
        row = QHBoxLayout()
        self.comp = [spin(-1, 1, v, 0.1, 3) for v in (0.0, 0.0, -1.0)]
        for s in self.comp:
            row.addWidget(s)
        lay.addLayout(row)
        row = QHBoxLayout()
        for text, fn in (("Add", self._add), ("Set", self._set), ("Delete", self._delete)):
            b = QPushButton(text)
            b.clicked.connect(fn)
            row.addWidget(b)
        lay.addLayout(row)
        # automatic choice (sim/auto_directions.choose_directions): n dips from the candidates' fast Stokes runs
        g = QGroupBox("Choose automatically")
        gf = QFormLayout(g)
        self.auto_n = QSpinBox()
        self.auto_n.setRange(1, 4)
        self.auto_n.setValue(2)
        gf.addRow("Dips", self.auto_n)
        self.auto_candidates = QSpinBox()
        self.auto_candidates.setRange(0, 200)
        self.auto_candidates.setValue(12)
        self.auto_candidates.setToolTip("directions spread over the allowed hemisphere, besides the hand choice "
                                        "(±x, ±y, -z); each is one fast Stokes dip (a quicker choice than the "
                                        f"command line's --auto-candidates {SPIRAL_COUNT})")
        gf.addRow("Spread candidates", self.auto_candidates)
        self.auto_button = QPushButton("Choose automatically")
        self.auto_button.clicked.connect(lambda: self.w.choose_directions_automatically(
            self.auto_n.value(), self.auto_candidates.value()))
        gf.addRow(self.auto_button)
        self.auto_summary = QLabel("")
        self.auto_summary.setWordWrap(True)
        gf.addRow(self.auto_summary)
        lay.addWidget(g)
        # the multi-immersion run (sim/hydrographics/multi_immersion.py): segmentation, seams, one pattern per dip
        g = QGroupBox("Multi-immersion run")
        gf = QFormLayout(g)
        # the GUI's preview runs the fast Stokes film (MultiImmersionInputs.film_model's preview value);
        # the pipeline's and the command line's default is the viscous sheet (§3.5.2)
        self.mi_model = QComboBox()
        self.mi_model.addItems(list(meta(MultiImmersionInputs, "film_model").choices))
        self.mi_model.setCurrentText(preview_preset(MultiImmersionInputs)["film_model"])
        self.mi_model.setToolTip(f"{option_tooltip(MultiImmersionInputs, 'film_model')}; preview: "
                                 f"{preview_preset(MultiImmersionInputs)['film_model']}")
        gf.addRow("Film model (preview)", self.mi_model)
        # the segmentation's energy (sim/hydrographics/region_labelling): seam against stretch, islands merged
        self.mi_seam_cost = option_spin(MultiImmersionInputs, "seam_cost_mm", 0.25, ceiling=1e3)
        gf.addRow("Seam cost", self.mi_seam_cost)
        self.mi_min_area = option_spin(MultiImmersionInputs, "min_region_area_mm2", 10.0, decimals=0, ceiling=1e5)
        gf.addRow("Min region area", self.mi_min_area)
        self.mi_run = QPushButton("Segment and print every dip")
        self.mi_run.clicked.connect(lambda: self.w.run_multi_immersion())
        gf.addRow(self.mi_run)
        self.thumbs = QHBoxLayout()
        self.thumbs.addStretch(1)
        gf.addRow(self.thumbs)
        self.mi_summary = QLabel("")
        self.mi_summary.setWordWrap(True)
        gf.addRow(self.mi_summary)
        lay.addWidget(g)
        self.thumb_labels: list = []
        window.project.directions_changed.connect(self.refresh)
        window.project.model_changed.connect(self.refresh)
        self.refresh()

    def _vec(self):
        return np.array([s.value() for s in self.comp])

    def show_patterns(self, files: list) -> None:
        """Per-direction pattern thumbnails (pattern_K.png of the run, in dip order)."""
        for lab in self.thumb_labels:
            self.thumbs.removeWidget(lab)
            lab.hide()  # (a removed label stays drawn where it was until its deferred delete)
            lab.setParent(None)
            lab.deleteLater()
        self.thumb_labels = []
        for k, f in files:
            lab = QLabel()
            pm = QPixmap(str(f))
            small = pm.scaled(96, 96, Qt.KeepAspectRatio, Qt.SmoothTransformation)
            lab.setPixmap(small)
            lab.setFixedSize(small.width() + 6, small.height() + 6)  # the frame hugs the pattern
            lab.setToolTip(f"dip {k}: {Path(f).name} ({pm.width()}×{pm.height()} px)")
            r, g, b = (int(255 * c) for c in REGION_COLOURS[(int(k) - 1) % len(REGION_COLOURS)])
            lab.setStyleSheet(f"border: 3px solid rgb({r},{g},{b});")  # dip k's region and arrow colour
            self.thumbs.insertWidget(len(self.thumb_labels), lab)
            self.thumb_labels.append(lab)

    def _add(self):
        v = self._vec()
        if np.linalg.norm(v) > 1e-9:
            self.w.add_direction(v)

    def _set(self):
        i = self.list.currentRow()
        v = self._vec()
        if i >= 0 and np.linalg.norm(v) > 1e-9:
            self.w.set_direction(i, v)

    def _delete(self):
        i = self.list.currentRow()
        if i >= 0:
            self.w.delete_direction(i)

    def _row(self, i):
        self.w.viewport.selected_direction = i
        if 0 <= i < len(self.w.project.directions):
            for s, v in zip(self.comp, self.w.project.directions[i]):
                s.setValue(float(v))

    def refresh(self):
        row = self.list.currentRow()
        self.list.blockSignals(True)
        self.list.clear()
        for i, d in enumerate(self.w.project.directions):
            self.list.addItem(f"direction {i + 1}: ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f})")
        if 0 <= row < self.list.count():
            self.list.setCurrentRow(row)
        self.list.blockSignals(False)
        self.w.viewport.selected_direction = self.list.currentRow()
        self.w.viewport.set_directions(self.w.project.directions)


class HydroPanel(QWidget):
    """Single-immersion hydrographics through fabsim.sim.hydrographics.pipeline.hydrograph."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        form = QFormLayout()
        # a named preset: 'preview' (the panel's start, a draft in seconds) or 'print' (the
        # pipeline's own values, as `fabsim hydrograph`); editing a preset's field shows 'custom'
        self.preset = QComboBox()
        for name, values in HYDRO_PRESETS.items():
            self.preset.addItem(f"{name} ({', '.join(f'{v} {k}' for k, v in values.items())})", name)
        self.preset.addItem("custom", None)
        self.preset.setToolTip("preview: a cheaper draft run; print: the pipeline's defaults (as the command line)")
        form.addRow("Preset", self.preset)
        self.dpi = option_spin(HydrographInputs, "dpi", 25, 0)
        form.addRow("Print DPI", self.dpi)
        self.model = QComboBox()
        self.model.addItems(list(meta(HydrographInputs, "film_model").choices))
        self.model.setToolTip(option_tooltip(HydrographInputs, "film_model"))
        form.addRow("Film model", self.model)
        # the model's pose in the film frame (HydrographInputs.pose: RX,RY,RZ deg, TX,TY,TZ mm)
        pose = default_of(HydrographInputs, "pose")
        self.rot = [spin(-360, 360, v, 5, 0) for v in pose[:3]]
        self.tr = [spin(-500, 500, v, 1, 1) for v in pose[3:]]
        for label, spins in (("Pose R (°)", self.rot), ("Pose T (mm)", self.tr)):
            row = QHBoxLayout()
            for sp in spins:
                sp.setToolTip(option_tooltip(HydrographInputs, "pose"))
                row.addWidget(sp)
            form.addRow(label, row)
        # a measured pose (the calibration panel's pose.json) replaces the one typed above
        self.pose_file_edit = QLineEdit()
        self.pose_file_edit.setPlaceholderText("(none: the pose above)")
        self.pose_file_edit.setToolTip(option_tooltip(HydrographInputs, "pose_file"))
        form.addRow("Pose file", path_row(self.pose_file_edit, self._browse_pose))
        lay.addLayout(form)
        self.run_button = QPushButton("Run hydrographic printing (F5)")
        self.run_button.clicked.connect(lambda: self.w.run_hydrographics())
        lay.addWidget(self.run_button)
        self.summary = QLabel("")
        self.summary.setWordWrap(True)
        lay.addWidget(self.summary)
        lay.addStretch(1)
        # the inputs live in the project (saved with it): edits go there, opening a project comes back
        self._syncing = False
        self.preset.activated.connect(lambda i: self._apply_preset(self.preset.itemData(i)))
        self.dpi.valueChanged.connect(lambda v: self._to_project("dpi", int(v)))
        self.model.currentTextChanged.connect(lambda t: self._to_project("film_model", t))
        for sp in self.rot + self.tr:
            sp.valueChanged.connect(lambda _v: self._to_project("pose", self.pose()))
        self.pose_file_edit.editingFinished.connect(lambda: self._to_project("pose_file", self.pose_file()))
        window.project.hydro_changed.connect(self.refresh)
        self.refresh()  # the project's inputs (before any: the start preset)

    def _to_project(self, name, value):
        if not self._syncing:
            self.w.project.set_hydro_setting(name, value)

    def _apply_preset(self, name: str | None) -> None:
        for k, v in HYDRO_PRESETS.get(name, {}).items():
            self.w.project.set_hydro_setting(k, v)
        self.refresh()

    def refresh(self):
        p = self.w.project
        h = {k: p.hydro_setting(k) for k in HYDRO_KEYS}
        self._syncing = True
        try:
            self.preset.setCurrentIndex(self.preset.findData(hydro_preset_of(p.hydro_settings)))
            self.dpi.setValue(int(h["dpi"]))
            self.model.setCurrentText(str(h["film_model"]))
            for sp, v in zip(self.rot + self.tr, h["pose"]):
                sp.setValue(float(v))
            self.pose_file_edit.setText(h["pose_file"] or "")
        finally:
            self._syncing = False

    def pose(self) -> tuple:
        return tuple(sp.value() for sp in self.rot + self.tr)

    def pose_file(self) -> str | None:
        return self.pose_file_edit.text().strip() or None

    def set_pose_file(self, path: str | None) -> None:
        self.pose_file_edit.setText(path or "")
        self._to_project("pose_file", self.pose_file())

    def _browse_pose(self):
        f, _ = QFileDialog.getOpenFileName(self, "Pose file", "", "JSON (*.json);;All files (*)")
        if f:
            self.set_pose_file(f)


class DropsPanel(QWidget):
    """Water drops: the live view (app/gui/drops_live.py: the scenes played with the mouse
    wiper, stepping off the UI thread), and a run to the end through
    fabsim.sim.droplets.simulation.droplets whose final mesh the viewport shows."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        self.live = None
        self.live_button = QPushButton("Open the live view")
        self.live_button.setToolTip("play a scene live in the centre of the window; on rain-on-glass left-drag "
                                    "moves the wiper")
        self.live_button.clicked.connect(lambda: self.open_live())
        lay.addWidget(self.live_button)
        self.centre_button = QPushButton("Show the live view")  # after a run's mesh took the centre
        self.centre_button.clicked.connect(lambda: self.w.show_centre("drops"))
        self.centre_button.hide()
        lay.addWidget(self.centre_button)
        box = QGroupBox("Run to the end")
        form = QFormLayout(box)
        self.scene = QComboBox()
        self.scene.addItems(["sessile", "shrinking-sphere", "two-drops", "lotus-leaf", "rain-on-glass"])
        form.addRow("Scene", self.scene)
        # the GUI's preview: a short run (DropletInputs.frames' preview value); the command line
        # runs the scene's own length (SCENE_DEFAULTS), shown in the tooltip
        self.frames = option_spin(DropletInputs, "frames", 10, 0, ceiling=100000)
        self.frames.setValue(preview_preset(DropletInputs)["frames"])
        self.frames.setToolTip(f"{option_tooltip(DropletInputs, 'frames')}; the scenes' own: "
                               + ", ".join(f"{k} {d['frames']}" for k, d in SCENE_DEFAULTS.items()))
        form.addRow("Frames (preview)", self.frames)
        self.run_button = QPushButton("Run drops")
        self.run_button.clicked.connect(lambda: self.w.run_drops())
        form.addRow(self.run_button)
        lay.addWidget(box)
        self.summary = QLabel("The run writes report.json; the final mesh is shown in the viewport.")
        self.summary.setWordWrap(True)
        lay.addWidget(self.summary)
        lay.addStretch(1)

    def open_live(self, scene: str = "rain-on-glass"):
        """Create the live view (once) in the centre of the window, where the 3D
        viewport is (the workflow dock is too narrow to wipe in), and return it."""
        if self.live is None:
            self.live = DropsLive(None, scene=scene)
            self.live.failed.connect(lambda msg: self.w.log(f"drops live view stopped: {msg}"))
            self.live_button.hide()
        self.w.show_centre("drops")
        return self.live

    def shutdown(self):
        if self.live is not None:
            self.live.shutdown()


class PatternPanel(QWidget):
    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        self.image = QLabel("no pattern yet")
        self.image.setAlignment(Qt.AlignCenter)
        self.image.setMinimumSize(160, 160)
        lay.addWidget(self.image, 1)
        self.info = QLabel("")
        lay.addWidget(self.info)
        row = QHBoxLayout()
        p = QPushButton("Print at 100 %…")
        p.clicked.connect(lambda: self.w.print_pattern())
        v = QPushButton("Preview…")
        v.setToolTip("the page as it will print at 100 % (Ctrl+Shift+P)")
        v.clicked.connect(lambda: self.w.print_preview())
        row.addWidget(v)
        e = QPushButton("Export PDF…")
        e.clicked.connect(lambda: self.w.export_pdf())
        row.addWidget(p)
        row.addWidget(e)
        lay.addLayout(row)
        self.pixmap = None

    def show_image(self, path):
        if path is None or not Path(path).is_file():
            self.pixmap = None
            self.image.setPixmap(QPixmap())  # (setPixmap clears the label's text: the text goes after it)
            self.image.setText("no pattern yet")
            self.info.setText("")
            return
        img = QImage(str(path))
        self.pixmap = QPixmap.fromImage(img)
        dpm = img.dotsPerMeterX()
        size = f"{img.width() / dpm * 1000:.1f} × {img.height() / dpm * 1000:.1f} mm" if dpm > 0 else ""
        self.info.setText(f"{Path(path).name}: {img.width()}×{img.height()} px {size}")
        self._rescale()

    def _rescale(self):
        if self.pixmap is not None:
            self.image.setPixmap(self.pixmap.scaled(self.image.size(), Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def resizeEvent(self, ev):
        super().resizeEvent(ev)
        self._rescale()


class ArtistPanel(QWidget):
    """The run folder's side_by_side.png (target texture | predicted appearance |
    ΔE00 map, per texel of the model's texture: sim/appearance_images.py), written by
    thermoforming and hydrographics alike, with report.json's `appearance` figures."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        lay = QVBoxLayout(self)
        self.labels = {"side_by_side": QLabel("—")}
        im = self.labels["side_by_side"]
        im.setAlignment(Qt.AlignCenter)
        im.setMinimumSize(240, 120)
        lay.addWidget(im, 1)
        lay.addLayout(self._delta_e_legend())
        self.stats_label = QLabel("")
        self.stats_label.setWordWrap(True)
        lay.addWidget(self.stats_label)
        self.pixmaps = {}
        self.stats = None

    def _delta_e_legend(self):
        """The ΔE map's colour scale (sim/appearance_images.delta_e_rgb: magma, black = no difference)."""
        bar = np.ascontiguousarray(delta_e_rgb(np.repeat(np.linspace(0.0, DELTA_E_MAP_MAX, 100)[None, :], 8, axis=0)))
        img = QImage(bar.data, bar.shape[1], bar.shape[0], 3 * bar.shape[1], QImage.Format_RGB888).copy()
        row = QHBoxLayout()
        row.addWidget(QLabel("ΔE00 0"))
        self.legend = QLabel()
        self.legend.setPixmap(QPixmap.fromImage(img))
        self.legend.setToolTip("CIEDE2000: black no difference, about 2 just noticeable, over 5 clearly "
                               "different; blue: not reached; grey: off the model")
        row.addWidget(self.legend)
        row.addWidget(QLabel(f"{DELTA_E_MAP_MAX:g}"))
        row.addStretch(1)
        return row

    def show_folder(self, folder):
        import json

        self.pixmaps, self.stats = {}, None
        f = None if folder is None else Path(folder) / "side_by_side.png"
        if f is not None and f.is_file():
            self.pixmaps["side_by_side"] = QPixmap(str(f))
        else:
            self.labels["side_by_side"].setPixmap(QPixmap())
            self.labels["side_by_side"].setText("—")
        rf = None if folder is None else Path(folder) / "report.json"
        app = json.loads(rf.read_text()).get("appearance") if rf is not None and rf.is_file() else None
        self.stats = app
        self.stats_label.setText(stats_line(app) if app else "")
        self._rescale()

    def _rescale(self):
        for key, pm in self.pixmaps.items():
            im = self.labels[key]
            im.setPixmap(pm.scaled(im.size(), Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def resizeEvent(self, ev):
        super().resizeEvent(ev)
        self._rescale()


class PlotPanel(QWidget):
    """Residual per step from report['steps'] (pyqtgraph), with a step scrubber
    that shows the step's record (phase, clamp height, pressure, Newton
    iterations, attached vertices) and, when the run kept its per-step
    positions (app/workbench/scrubber.py), the sheet's shape at that step in the viewport."""

    def __init__(self, window):
        super().__init__()
        import pyqtgraph as pg
        from PySide6.QtWidgets import QSlider

        lay = QVBoxLayout(self)
        self.plot = pg.PlotWidget()
        self.plot.setLogMode(y=True)
        self.plot.setLabel("bottom", "step")
        self.plot.setLabel("left", "relative Newton residual")
        self.curve = self.plot.plot([], [], pen=pg.mkPen((80, 170, 255), width=2), symbol="o", symbolSize=4)
        self.marker = pg.InfiniteLine(0, angle=90, pen=pg.mkPen((255, 200, 60), width=1))
        self.plot.addItem(self.marker)
        lay.addWidget(self.plot, 1)
        row = QHBoxLayout()
        self.slider = QSlider(Qt.Horizontal)
        self.slider.setRange(0, 0)
        self.slider.valueChanged.connect(self._scrub)
        self.step_label = QLabel("")
        row.addWidget(QLabel("step"))
        row.addWidget(self.slider, 1)
        row.addWidget(self.step_label, 2)
        lay.addLayout(row)
        self.w = window
        self.steps = []
        window.project.results_changed.connect(self.refresh)
        self.refresh()

    def refresh(self):
        r = self.w.project.report
        self.steps = (r or {}).get("steps", [])
        y = np.array([max(float(s.get("residual_relative") or 0.0), 1e-16) for s in self.steps])
        self.curve.setData(np.arange(len(y), dtype=float), y)
        if len(y):
            self.plot.enableAutoRange()
        else:  # no run: a plain empty frame (pyqtgraph's default range around 0 reads as data)
            self.plot.setRange(xRange=(0, 10), yRange=(-8, 0), padding=0)
        self.slider.setRange(0, max(0, len(self.steps) - 1))
        self.slider.setValue(max(0, len(self.steps) - 1))
        self._scrub(self.slider.value())

    def _scrub(self, i):
        self.marker.setValue(i)
        if not (0 <= i < len(self.steps)):
            self.step_label.setText("")
            return
        self.w.show_step(i, last=i == len(self.steps) - 1)
        s = self.steps[i]
        flags = "" if s.get("converged") else " not converged"
        vp = self.w.viewport
        shown = "" if vp.shown_field() == vp.field else "; colours: this step's area stretch"
        self.step_label.setText(f"{i}: {s.get('phase')}, clamp {s.get('clamp_z_mm', 0):.1f} mm, "
                                f"Δp {s.get('pressure_pa', 0):.0f} Pa, {s.get('newton_iterations')} Newton it., "
                                f"{s.get('attached')} attached{flags}{shown}")


class LogPanel(QPlainTextEdit):
    def __init__(self):
        super().__init__()
        self.setReadOnly(True)
        self.setMaximumBlockCount(5000)

    def log(self, text: str):
        self.appendPlainText(text)

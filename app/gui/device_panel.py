"""Device control panel: the view of app/device_control.DeviceController.

Connect (port fields, or Emulate: the project's pty emulators in-process),
home, jog, dip (from the current hydrographics report), heat, vacuum, live
status. The controller's threads report through a QObject bridge whose signals
are queued to the UI thread; the panel only shows snapshots and enables the
buttons the controller allows (the guided workflow). The emergency stop lives
in the main window's toolbar (always visible) and here; both call
`controller.estop()`.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (QFileDialog, QFormLayout, QGroupBox, QHBoxLayout, QLabel,
                               QLineEdit, QPushButton, QVBoxLayout, QWidget)

from fabsim.app.workbench.device_control import DeviceController
from fabsim.app.gui.panels import path_row, spin as _spin
from fabsim.sim.errors import FabsimError

ESTOP_STYLE = ("QPushButton, QToolButton {background: #c8141e; color: white; font-weight: bold; "
               "border: 2px solid #7a0008; border-radius: 4px; padding: 4px 10px;}"
               "QPushButton:pressed, QToolButton:pressed {background: #ff2a36;}")


class _Bridge(QObject):
    status = Signal(object)
    message = Signal(str, str)


def guide_text(snap: dict) -> str:
    """What the operator can do next, from a controller snapshot."""
    st = snap["state"]
    if st == "disconnected":
        return "1. Connect the stage and the bath/vacuum controller (or Emulate)."
    if st == "connecting":
        return "Connecting…"
    if st == "lost":
        return "A device is gone: check the cable, then Connect again."
    if snap["busy"]:
        step = f" ({snap['job_step']})" if snap.get("job_step") else ""
        return f"Running: {snap['busy']}{step}. EMERGENCY STOP halts it."
    stage = snap.get("stage")
    if stage is not None and stage.get("alarm") is not None:
        reset = " (it soft-resets the controller first)" if stage.get("locked") else ""
        return f"Stage alarm: {stage.get('alarm_text')}. Press Home{reset} once the cause is cleared."
    if stage is not None and not snap["homed"]:
        return "2. Home the stage ($H) before jogging or dipping."
    if stage is not None and stage.get("state") not in ("Idle", None):
        return f"Stage {stage.get('state')}: wait until it is Idle."
    return "3. Ready: heat the bath, choose the hydrographics report (a run sets it), dip."


def _button(text: str, slot) -> QPushButton:
    b = QPushButton(text)
    b.clicked.connect(slot)
    return b


def _row(*widgets) -> QHBoxLayout:
    """Buttons side by side (one form row)."""
    row = QHBoxLayout()
    for w in widgets:
        row.addWidget(w)
    return row


class DevicePanel(QWidget):
    """The devices' panel: its groups of widgets (connection, status, stage, dip, bath,
    vacuum forming), their actions on the controller, and the enabling rule (each button
    is on while the controller's snapshot allows its action)."""

    def __init__(self, window):
        super().__init__()
        self.w = window
        self.bridge = _Bridge()
        # always queued, also when emitted from the UI thread itself: snapshots are shown in the
        # order the controller made them (a poll queued earlier must not overtake a direct one)
        self.bridge.status.connect(self._on_status, Qt.QueuedConnection)
        self.bridge.message.connect(self._message, Qt.QueuedConnection)
        self.controller = DeviceController(on_status=self.bridge.status.emit,
                                           on_message=lambda lv, t: self.bridge.message.emit(lv, t))
        self.snapshot = self.controller.snapshot()
        self.time_scale = None          # emulated clock speed (None: 20, as `fabsim device --emulate`)
        self.status_updates = 0
        lay = QVBoxLayout(self)
        for group in (self._connection_group(), self._status_group(), self._stage_group(), self._dip_group(),
                      self._bath_group(), self._forming_group()):
            lay.addWidget(group)
        self.estop_button = QPushButton("EMERGENCY STOP")
        self.estop_button.setStyleSheet(ESTOP_STYLE)
        self.estop_button.clicked.connect(self.w.emergency_stop)
        lay.addWidget(self.estop_button)
        # the same stop as an application-wide action: the window keeps it in its
        # always-visible safety toolbar, whatever panel is shown
        self.estop_action = QAction("EMERGENCY STOP", self)
        self.estop_action.setShortcuts([QKeySequence("F12"), QKeySequence("Ctrl+Space")])
        self.estop_action.setShortcutContext(Qt.ApplicationShortcut)
        self.estop_action.setToolTip("Feed hold and soft reset of the stage, heater and pump off (F12)")
        self.estop_action.triggered.connect(self.w.emergency_stop)
        lay.addStretch(1)
        # the controller's allowed actions (snapshot["allowed"]) -> the buttons they enable
        self._buttons = {"connect": [self.connect_button, self.emulate_button],
                         "disconnect": [self.disconnect_button], "home": [self.home_button],
                         "jog": [self.jog_up, self.jog_down], "dip": [self.dip_button],
                         "heat": [self.heat_on, self.heat_off], "vacuum": [self.vac_on, self.vac_off],
                         "form": [self.form_button]}
        self._show(self.snapshot)

    # ----------------------------------------------------------------- widgets
    def _connection_group(self) -> QGroupBox:
        g = QGroupBox("Connection")
        f = QFormLayout(g)
        self.stage_port = QLineEdit()
        self.stage_port.setPlaceholderText("/dev/ttyUSB0 (GRBL 1.1)")
        self.bath_port = QLineEdit()
        self.bath_port.setPlaceholderText("/dev/ttyACM0 (bath / vacuum controller)")
        self.former_port = QLineEdit()
        self.former_port.setPlaceholderText("/dev/ttyACM1 (vacuum former, optional)")
        f.addRow("Stage port", self.stage_port)
        f.addRow("Bath port", self.bath_port)
        f.addRow("Former port", self.former_port)
        self.connect_button = _button("Connect", self.connect_ports)
        self.emulate_button = _button("Emulate", lambda: self.emulate())
        self.emulate_button.setToolTip("Start the stage and bath emulators on pseudo-terminals in this process")
        self.disconnect_button = _button("Disconnect", self.disconnect)
        f.addRow(_row(self.connect_button, self.emulate_button, self.disconnect_button))
        return g

    def _status_group(self) -> QGroupBox:
        g = QGroupBox("Status")
        f = QFormLayout(g)
        self.state_label = QLabel("disconnected")
        self.pos_label = QLabel("–")
        self.bath_label = QLabel("–")
        self.former_label = QLabel("–")
        for lab in (self.state_label, self.pos_label, self.bath_label, self.former_label):
            lab.setWordWrap(True)  # live status lines: long ones wrap instead of widening the dock
        f.addRow("Session", self.state_label)
        f.addRow("Stage", self.pos_label)
        f.addRow("Bath", self.bath_label)
        f.addRow("Former", self.former_label)
        self.guide = QLabel("")
        self.guide.setWordWrap(True)
        f.addRow(self.guide)
        return g

    def _stage_group(self) -> QGroupBox:
        g = QGroupBox("Stage")
        f = QFormLayout(g)
        self.home_button = _button("Home ($H)", lambda: self.controller.home())
        f.addRow(self.home_button)
        self.jog_step = _spin(0.01, 400, 5.0, 1.0, 2, " mm")
        self.jog_feed = _spin(1, 6000, 600, 50, 0, " mm/min")
        f.addRow("Jog step", self.jog_step)
        f.addRow("Jog feed", self.jog_feed)
        self.jog_up = _button("▲ Up", lambda: self.jog(+1))
        self.jog_down = _button("▼ Down", lambda: self.jog(-1))
        f.addRow(_row(self.jog_up, self.jog_down))
        return g

    def _dip_group(self) -> QGroupBox:
        g = QGroupBox("Dip (from the hydrographics report)")
        f = QFormLayout(g)
        self.report_edit = QLineEdit()
        self.report_edit.setPlaceholderText("report.json of a hydrographics run")
        self.report_edit.textChanged.connect(lambda _t: self._show(self.snapshot))
        f.addRow("Report", path_row(self.report_edit, self._browse_report))
        self.start_z = _spin(-400, 0, -100, 1, 1, " mm")
        self.activation = _spin(0, 600, 20, 1, 1, " s")
        self.hold = _spin(0, 600, 5, 1, 1, " s")
        f.addRow("Start Z", self.start_z)
        f.addRow("Activation wait", self.activation)
        f.addRow("Hold", self.hold)
        self.dip_button = _button("Dip", self.dip)
        f.addRow(self.dip_button)
        return g

    def _bath_group(self) -> QGroupBox:
        g = QGroupBox("Bath / vacuum former")
        f = QFormLayout(g)
        self.set_point = _spin(0, 250, 30, 0.5, 1, " °C")
        f.addRow("Set-point", self.set_point)
        self.heat_on = _button("Heat on", lambda: self.controller.heat(self.set_point.value(), True))
        self.heat_off = _button("Heat off", lambda: self.controller.heat(self.set_point.value(), False))
        f.addRow(_row(self.heat_on, self.heat_off))
        self.vac_on = _button("Vacuum on", lambda: self.controller.vacuum(True))
        self.vac_off = _button("Vacuum off", lambda: self.controller.vacuum(False))
        f.addRow(_row(self.vac_on, self.vac_off))
        return g

    def _forming_group(self) -> QGroupBox:
        g = QGroupBox("Vacuum forming")  # (a group title does not wrap: the long one widened the dock)
        f = QFormLayout(g)
        note = QLabel("On the former's controller; the stage lowers the clamp.")
        note.setWordWrap(True)
        f.addRow(note)
        self.form_heat_s = _spin(1, 3600, 300, 10, 0, " s")
        self.form_heater_c = _spin(0, 250, 150, 5, 0, " °C")
        self.form_cool_s = _spin(0, 3600, 60, 10, 0, " s")
        self.form_work_z = _spin(-400, 0, -120, 1, 1, " mm")
        f.addRow("Heating time", self.form_heat_s)
        f.addRow("Heater set-point", self.form_heater_c)
        f.addRow("Cooling (vacuum on)", self.form_cool_s)
        f.addRow("Clamp Z on the mold", self.form_work_z)
        self.form_button = _button("Form (heat, lower, vacuum, cool)", self.form)
        f.addRow(self.form_button)
        return g

    # ----------------------------------------------------------------- actions
    def connect_ports(self) -> bool:
        return self.controller.connect(self.stage_port.text(), self.bath_port.text(),
                                       former_port=self.former_port.text())

    def emulate(self, time_scale: float | None = None) -> bool:
        return self.controller.connect(emulate=True, time_scale=time_scale or self.time_scale)

    def disconnect(self):
        threading.Thread(target=self.controller.disconnect, name="device-disconnect", daemon=True).start()

    def jog(self, sign: int) -> bool:
        return self.controller.jog(sign * self.jog_step.value(), self.jog_feed.value())

    def dip(self) -> bool:
        rep = self.report_edit.text().strip()
        if not rep:
            self.w.show_message("Dip", "Run a hydrographics simulation first (or choose its report.json): the dip "
                                "takes its speed, depth and start gap from it.")
            return False
        log = Path(self.w.run_root) / f"dip-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"
        try:
            return self.controller.dip(rep, log, start_z_mm=self.start_z.value(), activation_s=self.activation.value(),
                                       hold_s=self.hold.value())
        except FabsimError as exc:
            self.w.show_message("Cannot dip", exc.one_line())
            return False

    def form(self) -> bool:
        log = Path(self.w.run_root) / f"thermoform-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"
        try:
            return self.controller.form(log, heat_s=self.form_heat_s.value(), heater_c=self.form_heater_c.value(),
                                        cool_s=self.form_cool_s.value(), work_z_mm=self.form_work_z.value())
        except FabsimError as exc:
            self.w.show_message("Cannot form", exc.one_line())
            return False

    def set_report(self, path) -> None:
        """The current hydrographics run's report (the window calls this when a run ends)."""
        self.report_edit.setText("" if path is None else str(path))

    def _browse_report(self):
        f, _ = QFileDialog.getOpenFileName(self, "Hydrographics report", "", "report.json (*.json)")
        if f:
            self.report_edit.setText(f)

    # ------------------------------------------------------------------- views
    def _on_status(self, snap: dict) -> None:
        self.status_updates += 1
        self._show(snap)

    def _show(self, snap: dict) -> None:
        self.snapshot = snap
        st = snap["state"]
        extra = " (emulated)" if snap.get("emulated") else ""
        busy = f", running {snap['busy']}" if snap.get("busy") else ""
        self.state_label.setText(f"{st}{extra}{busy}" + (", homed" if snap.get("homed") else ""))
        s = snap.get("stage")
        if s is None:
            self.pos_label.setText("–")
        else:
            z = "?" if s.get("z_mm") is None else f"{s['z_mm']:.3f} mm"
            feed = "" if not s.get("feed_mm_min") else f", {s['feed_mm_min']:.0f} mm/min"
            alarm = f", ALARM:{s['alarm']}" if s.get("alarm") is not None else ""
            self.pos_label.setText(f"{s.get('state')}: Z {z}{feed}{alarm}")
        for label, b in ((self.bath_label, snap.get("bath")), (self.former_label, snap.get("former"))):
            if not b:
                label.setText("–")
                continue
            timer = f", timer {b['TIMER']:.0f} s" if b.get("TIMER") else ""
            temp = "no reading" if b.get("T") is None else f"{b['T']:.2f} °C"
            label.setText(f"T {temp} (set {b.get('SP', 0):.1f}), heater "
                          f"{'on' if b.get('EN') else 'off'}, vacuum {'on' if b.get('VAC') else 'off'}{timer}"
                          + (f", FAULT {b['FAULT']}" if b.get("FAULT", "NONE") != "NONE" else ""))
        allowed = dict(snap["allowed"])
        allowed["dip"] = allowed.get("dip") and bool(self.report_edit.text().strip())  # the dip needs its report
        for k, buttons in self._buttons.items():
            for btn in buttons:
                btn.setEnabled(bool(allowed.get(k)))
        for wdg in (self.stage_port, self.bath_port, self.former_port):
            wdg.setEnabled(bool(allowed.get("connect")))
        self.guide.setText(guide_text(snap))

    def _message(self, level: str, text: str) -> None:
        if level == "error":
            self.w.show_message("Devices", text)
        else:
            self.w.log(f"devices: {text}")

    def shutdown(self) -> None:
        self.controller.disconnect()

"""Emulator of resources/firmware/bath_controller behind a pseudo-terminal:
the same lines on the wire (devices/PROTOCOL.md), a first-order thermal model
on the shared clock (dT/dt = heat_rate·heater − (T − T_ambient)/tau), the
heater's bang-bang control with 0.5 °C hysteresis, the heating timer, the
watchdog and the over-temperature latch. Faults: `vanish`, `hang`,
`malformed_every`, `inject`, `sensor_fault`, `force_temperature`.
"""
from __future__ import annotations

from fabsim.devices.bath import ERRORS
from fabsim.devices.common import PtyEmulator, SimClock

ROLES = {
    # heat rate °C/s with the heater on, cooling time constant s, max set-point, over-temperature
    "BATH": dict(heat_rate=0.01, tau=3000.0, max_sp=60.0, overtemp=70.0, ambient=20.0),
    "FORMER": dict(heat_rate=1.0, tau=300.0, max_sp=250.0, overtemp=280.0, ambient=20.0),
}


class BathEmulator(PtyEmulator):
    THREAD_NAME = "bath-emulator"
    POLL_S = 0.005
    MALFORMED = b"S T=2\xff\r\n#@!garbage\r\n"

    def __init__(self, clock: SimClock | None = None, role: str = "BATH", t_initial: float | None = None,
                 set_point: float = 30.0, watchdog_s: float = 10.0):
        self.clock = clock or SimClock(1.0)
        self.role = role
        self.p = dict(ROLES[role])
        self.T = float(self.p["ambient"] if t_initial is None else t_initial)
        self.sp = float(set_point)
        self.heat_enabled = False
        self.heater_on = False
        self.vac = False
        self.timer_end: float | None = None
        self.wd_s = float(watchdog_s)
        self.fault = "NONE"
        self._init_wire()
        self.received: list[tuple[float, str]] = []
        self.events: list[tuple[float, str]] = []
        self.vac_log: list[tuple[float, bool]] = []
        self._t = self.clock.now()
        self._last_cmd = self._t
        self._buf = b""

    def _on_start(self) -> None:
        self._line(f"! BOOT fabsim-bath 1 ROLE={self.role}")

    # faults
    def vanish(self) -> None:
        """USB pulled: the pty closes; the board's watchdog later switches the outputs off."""
        with self._lock:
            self.events.append((self.clock.now(), "vanish"))
            self._close()

    def hang(self) -> None:
        with self._lock:
            self.answering = False

    def sensor_fault(self) -> None:
        with self._lock:
            self.fault = "SENSOR"
            self._outputs_off()
            self._line("! SENSOR")

    def force_temperature(self, celsius: float) -> None:
        with self._lock:
            self.T = float(celsius)

    # internals
    def _outputs_off(self) -> None:
        self.heat_enabled = False
        self.heater_on = False
        self.timer_end = None
        if self.vac:
            self.vac_log.append((self.clock.now(), False))
        self.vac = False

    def _physics(self, t: float) -> None:
        dt = t - self._t
        self._t = t
        if dt <= 0:
            return
        p = self.p
        active = self.heat_enabled or self.timer_end is not None
        if self.fault != "NONE":
            active = False
        if active:
            if self.T < self.sp - 0.5:
                self.heater_on = True
            elif self.T > self.sp + 0.5:
                self.heater_on = False
        else:
            self.heater_on = False
        # exact first-order step (dt may be large under a fast clock)
        import math
        T_inf = p["ambient"] + (p["heat_rate"] * p["tau"] if self.heater_on else 0.0)
        self.T = T_inf + (self.T - T_inf) * math.exp(-dt / p["tau"])
        if self.timer_end is not None and t >= self.timer_end:
            self.timer_end = None
            self._line("! TIMER DONE")
        if self.T > p["overtemp"] and self.fault == "NONE":
            self.fault = "OVERTEMP"
            self._outputs_off()
            self._line(f"! OVERTEMP T={self.T:.2f}")
        if self.wd_s > 0 and t - self._last_cmd > self.wd_s and (self.heat_enabled or self.vac
                                                                  or self.timer_end is not None):
            self._outputs_off()
            self.events.append((t, "watchdog"))
            self._line("! WATCHDOG")

    def _execute(self, line: str, t: float) -> None:
        self.received.append((t, line))
        self._last_cmd = t
        f = line.strip().split()
        if not f:
            return
        cmd, args = f[0].upper(), f[1:]

        def num(lo, hi):
            if len(args) != 1:
                raise ValueError(2)
            try:
                v = float(args[0])
            except ValueError:
                raise ValueError(2) from None
            if not (lo <= v <= hi):
                raise ValueError(3)
            return v

        try:
            if cmd == "ID?":
                self._line(f"OK ID fabsim-bath 1 ROLE={self.role}")
            elif cmd == "S?":
                left = max(0.0, self.timer_end - t) if self.timer_end is not None else 0.0
                temp = "nan" if self.fault == "SENSOR" else f"{self.T:.2f}"   # the firmware's print of NAN
                self._line(f"OK S T={temp} SP={self.sp:.2f} HEAT={int(self.heater_on)} "
                           f"EN={int(self.heat_enabled)} VAC={int(self.vac)} TIMER={left:.1f} FAULT={self.fault}")
            elif cmd == "SP":
                self.sp = num(0.0, self.p["max_sp"])
                self._line(f"OK SP={self.sp:.2f}")
            elif cmd == "HEAT":
                on = num(0, 1) == 1
                if on and self.fault == "SENSOR":
                    raise ValueError(4)
                if on and self.fault == "OVERTEMP":
                    raise ValueError(6)
                self.heat_enabled = on
                self._line(f"OK HEAT={int(on)}")
            elif cmd == "VAC":
                on = num(0, 1) == 1
                if on != self.vac:
                    self.vac_log.append((t, on))
                self.vac = on
                self._line(f"OK VAC={int(on)}")
            elif cmd == "TIMER":
                s = num(0.0, 86400.0)
                if s > 0 and self.fault != "NONE":
                    raise ValueError(4 if self.fault == "SENSOR" else 6)
                self.timer_end = t + s if s > 0 else None
                self._line(f"OK TIMER={s:.1f}")
            elif cmd == "WD":
                self.wd_s = num(1.0, 600.0)
                self._line(f"OK WD={self.wd_s:.1f}")
            elif cmd == "STOP":
                self._outputs_off()
                if self.fault == "OVERTEMP":
                    self.fault = "NONE"
                self._line("OK STOP")
            else:
                raise ValueError(1)
        except ValueError as exc:
            code = int(exc.args[0])
            self._line(f"ERR {code} {ERRORS[code]}")

    def _tick(self, t: float) -> None:
        self._physics(t)

    def _receive(self, data: bytes, t: float) -> None:
        self._buf += data
        while b"\n" in self._buf:
            raw, self._buf = self._buf.split(b"\n", 1)
            if len(raw) > 64:
                self._line("ERR 5 line too long")
                continue
            if not self.answering:
                continue
            self._execute(raw.decode("ascii", "replace").strip("\r"), t)

// fabsim bath / vacuum-former controller (devices/PROTOCOL.md, section 2).
//
// Board: Arduino Uno/Nano. One sketch for both appliances; ROLE selects the
// limits. Wiring (change the pins below to suit):
//   A0  NTC 100k thermistor (beta 3950) to GND, 4.7k pull-up to 5 V
//       (bath: in the water; former: at the sheet under the heater)
//   D7  heater SSR (bath heating rod / former heater), HIGH = on
//   D8  vacuum pump relay, HIGH = on (former)
// Serial 115200 8N1, ASCII lines ending in \n, one reply per command.
// Safety: watchdog (no command for WD s -> outputs off), over-temperature latch,
// sensor open/short detection, heating refused on a fault.

#include <Arduino.h>
#include <math.h>

#define ROLE_BATH 1
#define ROLE_FORMER 2
#ifndef ROLE
#define ROLE ROLE_BATH
#endif

const uint8_t PIN_THERM = A0;
const uint8_t PIN_HEATER = 7;
const uint8_t PIN_VACUUM = 8;

#if ROLE == ROLE_BATH
const char *ROLE_NAME = "BATH";
const float MAX_SP = 60.0;
const float OVERTEMP = 70.0;
#else
const char *ROLE_NAME = "FORMER";
const float MAX_SP = 250.0;
const float OVERTEMP = 280.0;
#endif

const float HYST = 0.5;          // thermostat hysteresis, degC
const float R_PULLUP = 4700.0, R0 = 100000.0, BETA = 3950.0, T0K = 298.15;

float setPoint = 30.0;
bool heatEnabled = false, heaterOn = false, vacuumOn = false, timerActive = false;
unsigned long timerEndMs = 0, lastCmdMs = 0, lastControlMs = 0;
float watchdogS = 10.0;
float temperature = NAN;
enum Fault { FAULT_NONE, FAULT_SENSOR, FAULT_OVERTEMP } fault = FAULT_NONE;

char line[65];
uint8_t lineLen = 0;
bool lineTooLong = false;

const char *faultName() {
  switch (fault) {
    case FAULT_SENSOR: return "SENSOR";
    case FAULT_OVERTEMP: return "OVERTEMP";
    default: return "NONE";
  }
}

float readTemperature() {
  // average 8 samples; open (adc ~1023) or shorted (adc ~0) sensor -> NAN
  long sum = 0;
  for (uint8_t i = 0; i < 8; i++) sum += analogRead(PIN_THERM);
  float adc = sum / 8.0;
  if (adc < 5 || adc > 1018) return NAN;
  float r = R_PULLUP * adc / (1023.0 - adc);
  float tk = 1.0 / (1.0 / T0K + log(r / R0) / BETA);
  return tk - 273.15;
}

void outputsOff() {
  heatEnabled = false;
  timerActive = false;
  heaterOn = false;
  vacuumOn = false;
  digitalWrite(PIN_HEATER, LOW);
  digitalWrite(PIN_VACUUM, LOW);
}

void control() {
  temperature = readTemperature();
  if (isnan(temperature)) {
    if (fault != FAULT_SENSOR) {
      fault = FAULT_SENSOR;
      outputsOff();
      Serial.println(F("! SENSOR"));
    }
    return;
  }
  if (fault == FAULT_SENSOR) fault = FAULT_NONE;      // sensor back: heating may be enabled again
  if (temperature > OVERTEMP && fault != FAULT_OVERTEMP) {
    fault = FAULT_OVERTEMP;
    outputsOff();
    Serial.print(F("! OVERTEMP T="));
    Serial.println(temperature, 2);
    return;
  }
  if (timerActive && (long)(millis() - timerEndMs) >= 0) {
    timerActive = false;
    Serial.println(F("! TIMER DONE"));
  }
  bool active = (heatEnabled || timerActive) && fault == FAULT_NONE;
  if (!active) heaterOn = false;
  else if (temperature < setPoint - HYST) heaterOn = true;
  else if (temperature > setPoint + HYST) heaterOn = false;
  digitalWrite(PIN_HEATER, heaterOn ? HIGH : LOW);
  digitalWrite(PIN_VACUUM, vacuumOn ? HIGH : LOW);
  if (watchdogS > 0 && (heatEnabled || timerActive || vacuumOn) &&
      millis() - lastCmdMs > (unsigned long)(watchdogS * 1000.0)) {
    outputsOff();
    Serial.println(F("! WATCHDOG"));
  }
}

void err(uint8_t code) {
  static const char *const text[] = {"", "unknown command", "bad number", "value out of range",
                                     "sensor fault: heater refused", "line too long",
                                     "over-temperature latched: send STOP first"};
  Serial.print(F("ERR "));
  Serial.print(code);
  Serial.print(' ');
  Serial.println(text[code]);
}

// parse exactly one number argument in [lo, hi]; returns error code or 0
uint8_t number(const char *arg, float lo, float hi, float *out) {
  if (arg == NULL || *arg == 0) return 2;
  char *end;
  double v = strtod(arg, &end);
  while (*end == ' ') end++;
  if (end == arg || *end != 0) return 2;
  if (v < lo || v > hi) return 3;
  *out = (float)v;
  return 0;
}

void execute(char *s) {
  lastCmdMs = millis();
  while (*s == ' ') s++;
  if (*s == 0) return;
  char *arg = strchr(s, ' ');
  if (arg) { *arg++ = 0; while (*arg == ' ') arg++; }
  for (char *p = s; *p; p++) *p = toupper(*p);
  float v;
  uint8_t e;
  if (!strcmp(s, "ID?")) {
    Serial.print(F("OK ID fabsim-bath 1 ROLE="));
    Serial.println(ROLE_NAME);
  } else if (!strcmp(s, "S?")) {
    float left = timerActive ? (long)(timerEndMs - millis()) / 1000.0 : 0.0;
    if (left < 0) left = 0;
    Serial.print(F("OK S T="));
    if (isnan(temperature)) Serial.print(F("nan")); else Serial.print(temperature, 2);
    Serial.print(F(" SP=")); Serial.print(setPoint, 2);
    Serial.print(F(" HEAT=")); Serial.print(heaterOn ? 1 : 0);
    Serial.print(F(" EN=")); Serial.print(heatEnabled ? 1 : 0);
    Serial.print(F(" VAC=")); Serial.print(vacuumOn ? 1 : 0);
    Serial.print(F(" TIMER=")); Serial.print(left, 1);
    Serial.print(F(" FAULT=")); Serial.println(faultName());
  } else if (!strcmp(s, "SP")) {
    if ((e = number(arg, 0, MAX_SP, &v))) return err(e);
    setPoint = v;
    Serial.print(F("OK SP=")); Serial.println(setPoint, 2);
  } else if (!strcmp(s, "HEAT")) {
    if ((e = number(arg, 0, 1, &v))) return err(e);
    if (v == 1 && fault == FAULT_SENSOR) return err(4);
    if (v == 1 && fault == FAULT_OVERTEMP) return err(6);
    heatEnabled = (v == 1);
    Serial.print(F("OK HEAT=")); Serial.println(heatEnabled ? 1 : 0);
  } else if (!strcmp(s, "VAC")) {
    if ((e = number(arg, 0, 1, &v))) return err(e);
    vacuumOn = (v == 1);
    digitalWrite(PIN_VACUUM, vacuumOn ? HIGH : LOW);
    Serial.print(F("OK VAC=")); Serial.println(vacuumOn ? 1 : 0);
  } else if (!strcmp(s, "TIMER")) {
    if ((e = number(arg, 0, 86400, &v))) return err(e);
    if (v > 0 && fault != FAULT_NONE) return err(fault == FAULT_SENSOR ? 4 : 6);
    timerActive = v > 0;
    timerEndMs = millis() + (unsigned long)(v * 1000.0);
    Serial.print(F("OK TIMER=")); Serial.println(v, 1);
  } else if (!strcmp(s, "WD")) {
    if ((e = number(arg, 1, 600, &v))) return err(e);
    watchdogS = v;
    Serial.print(F("OK WD=")); Serial.println(watchdogS, 1);
  } else if (!strcmp(s, "STOP")) {
    outputsOff();
    if (fault == FAULT_OVERTEMP) fault = FAULT_NONE;
    Serial.println(F("OK STOP"));
  } else {
    err(1);
  }
}

void setup() {
  pinMode(PIN_HEATER, OUTPUT);
  pinMode(PIN_VACUUM, OUTPUT);
  outputsOff();
  Serial.begin(115200);
  lastCmdMs = millis();
  temperature = readTemperature();
  Serial.print(F("! BOOT fabsim-bath 1 ROLE="));
  Serial.println(ROLE_NAME);
}

void loop() {
  while (Serial.available()) {
    char c = Serial.read();
    if (c == '\r') continue;
    if (c == '\n') {
      if (lineTooLong) err(5);
      else { line[lineLen] = 0; execute(line); }
      lineLen = 0;
      lineTooLong = false;
    } else if (lineLen < sizeof(line) - 1) {
      line[lineLen++] = c;
    } else {
      lineTooLong = true;
    }
  }
  if (millis() - lastControlMs >= 200) {     // 5 Hz control loop
    lastControlMs = millis();
    control();
  }
}

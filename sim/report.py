"""The run report (`report.json`), built while the run goes, not afterwards.

Keys (documented in the README): pipeline, version, inputs, timings_s (total
and one per stage), mesh, operators (used / left_out with reasons), error (the
method's own estimates), warnings, ok, not_ok (why ok is false: an unconverged
step, a result outside the method's validity; empty when ok), plus
pipeline-specific sections.
"""
from __future__ import annotations

import json
import math
import time
from contextlib import contextmanager
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
from fabsim import __version__


def plain(value: Any) -> Any:
    """Turn numpy scalars/arrays, dataclasses and paths into JSON-ready values.

    Non-finite floats become None: JSON has no NaN, and a NaN in a report must
    never pass for a number.
    """
    if is_dataclass(value) and not isinstance(value, type):
        return plain(asdict(value))
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Path):
        return str(value)
    return value


class Report:
    """Accumulates one run's report. Stages are timed with `with report.stage(name):`."""

    def __init__(self, pipeline: str, inputs: dict[str, Any]):
        self._t0 = time.perf_counter()
        self.data: dict[str, Any] = {
            "pipeline": pipeline,
            "version": __version__,
            "inputs": plain(inputs),
            "timings_s": {},
            "mesh": {},
            "operators": {"used": {}, "left_out": {}},
            "error": {},
            "warnings": [],
            "ok": False,
            "not_ok": [],
        }

    @contextmanager
    def stage(self, name: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            timings = self.data["timings_s"]
            timings[name] = timings.get(name, 0.0) + time.perf_counter() - t

    def prior_stage(self, name: str, seconds: float) -> None:
        """A stage run before this report began (e.g. the direction search the CLI ran
        to choose the inputs): timed under `name` and counted in `total`."""
        self.data["timings_s"][name] = self.data["timings_s"].get(name, 0.0) + float(seconds)
        self._t0 -= float(seconds)

    def operator(self, name: str, used: bool, why: str) -> None:
        """Record that an operator (one thesis equation/step) is on or off, and why."""
        self.data["operators"]["used" if used else "left_out"][name] = why

    def warn(self, message: str) -> None:
        if message not in self.data["warnings"]:
            self.data["warnings"].append(message)

    def not_ok(self, message: str) -> None:
        """The run finished but its result cannot be trusted (a step that did not
        converge, a result outside the method's validity): said in the warnings and
        under `not_ok`, and `ok` is false whatever finish() is told."""
        self.warn(message)
        if message not in self.data["not_ok"]:
            self.data["not_ok"].append(message)

    def set(self, key: str, value: Any) -> None:
        self.data[key] = plain(value)

    def update(self, key: str, values: dict[str, Any]) -> None:
        self.data.setdefault(key, {}).update(plain(values))

    def finish(self, ok: bool = True) -> dict[str, Any]:
        self.data["timings_s"]["total"] = time.perf_counter() - self._t0
        self.data["ok"] = bool(ok) and not self.data["not_ok"]
        self.data = plain(self.data)
        return self.data

    def to_json(self) -> str:
        return json.dumps(self.data, indent=2, allow_nan=False)

"""One source of defaults (sim/options.py): every pipeline input carries its default,
unit, range and help in its dataclass field, the command line is built from it, and
the pipelines' validate() agrees with the ranges the metadata states."""
from __future__ import annotations

import dataclasses
import math
import re

import pytest

from fabsim.app.cli.droplets import droplet_inputs_from_args
from fabsim.app.cli.fit_material import fit_inputs_from_args
from fabsim.app.cli.hydrograph import hydrograph_inputs_from_args, pose_from_args
from fabsim.app.cli.main import _join_signed_lists, build_parser, main
from fabsim.app.cli.options import inputs_from_args, option_values
from fabsim.app.cli.thermoform import thermoform_inputs_from_args
from fabsim.devices.jobs import DipParams, ThermoformParams
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.errors import InputError
from fabsim.sim.hydrographics.inputs import HydrographInputs, MultiImmersionInputs
from fabsim.sim.options import default_of, field_type, format_value, help_text, meta, option_of, options
from fabsim.sim.thermoforming.fit_material import FitInputs
from fabsim.sim.thermoforming.inputs import ThermoformInputs

INPUTS = [ThermoformInputs, HydrographInputs, MultiImmersionInputs, DropletInputs, FitInputs, DipParams,
          ThermoformParams]
# a field name ending so holds a physical quantity: its metadata must name the unit
UNIT_SUFFIXES = ("_mm", "_mm2", "_mm3", "_pa", "_mpa", "_deg", "_s", "_c", "_mm_s", "_mm_min", "_n_m3", "_kg_m3")
COMMANDS = {"thermoform": ThermoformInputs, "hydrograph": HydrographInputs, "droplets": DropletInputs,
            "fit-material": FitInputs}


@pytest.mark.parametrize("cls", INPUTS, ids=lambda c: c.__name__)
def test_every_field_is_an_option_with_help_and_unit(cls):
    for f in dataclasses.fields(cls):
        opt = option_of(f)
        assert opt is not None, f"{cls.__name__}.{f.name} is not declared with option()"
        assert opt.help.strip(), f"{cls.__name__}.{f.name} has no help"
        if f.name.endswith(UNIT_SUFFIXES):
            assert opt.unit, f"{cls.__name__}.{f.name} has no unit"
        if opt.range is not None:
            d = default_of(cls, f.name)
            assert d is None or opt.range.contains(d), f"{cls.__name__}.{f.name}: default {d} outside {opt.range.text()}"
        if opt.choices is not None:
            assert default_of(cls, f.name) in opt.choices + (None,)


def _option_lines(command: str, monkeypatch, capsys) -> dict:
    """{--option: its help text} of `fabsim COMMAND --help` (continuation lines joined)."""
    monkeypatch.setenv("COLUMNS", "200")
    with pytest.raises(SystemExit):
        main([command, "--help"])
    lines, last = {}, None
    for line in capsys.readouterr().out.splitlines():
        m = re.match(r"  (--[\w-]+)(?: (?:[A-Z_.]+|\{[^}]*\}))?(?:\s{2,}(.*))?$", line)
        if m:
            last = m.group(1)
            lines[last] = m.group(2) or ""
        elif last and line.startswith(" " * 10):
            lines[last] = f"{lines[last]} {line.strip()}".strip()
        else:
            last = None
    return lines


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_shows_each_default_from_the_dataclass(command, monkeypatch, capsys):
    cls = COMMANDS[command]
    lines = _option_lines(command, monkeypatch, capsys)
    shown = 0
    for f, opt in options(cls):
        if opt.cli is None or opt.cli not in lines or isinstance(default_of(cls, f.name), bool):
            continue
        d = default_of(cls, f.name)
        if d is None and opt.default_text is None:
            continue
        want = opt.default_text or opt.cli_default or format_value(d)
        if command == "droplets" and opt.default_text == "scene default":
            continue  # spelled out from SCENE_DEFAULTS (below)
        assert want in lines[opt.cli], f"{command} {opt.cli}: '{lines[opt.cli]}' does not show the default {want}"
        shown += 1
    assert shown >= 5


def test_droplets_help_shows_the_scene_defaults(monkeypatch, capsys):
    from fabsim.sim.droplets.simulation import SCENE_DEFAULTS

    lines = _option_lines("droplets", monkeypatch, capsys)
    assert f"faucet {format_value(SCENE_DEFAULTS['faucet']['column_length'])}" in lines["--column-length"]
    assert f"rain-on-glass {SCENE_DEFAULTS['rain-on-glass']['drops']}" in lines["--drops"]


def _parse(argv):
    return build_parser().parse_args(_join_signed_lists(argv))


def test_command_line_defaults_are_the_dataclass_defaults(tmp_path):
    """No option given: each command builds exactly the dataclass' default record."""
    assert thermoform_inputs_from_args(_parse(["thermoform", "m.obj"])) == ThermoformInputs(mold_path="m.obj")
    assert hydrograph_inputs_from_args(_parse(["hydrograph", "m.obj"])) == HydrographInputs(model_path="m.obj")
    assert droplet_inputs_from_args(_parse(["droplets", "sessile"])) == DropletInputs(scene="sessile")
    got = fit_inputs_from_args(_parse(["fit-material", "x.csv"]), tmp_path / "fit")
    assert got == FitInputs(measurement_path="x.csv", cache_dir=got.cache_dir)
    assert inputs_from_args(ThermoformParams, _parse(["device", "thermoform", "--emulate"])) == ThermoformParams()
    dip = option_values(DipParams, _parse(["device", "dip", "--emulate"]))
    assert DipParams(**{k: v for k, v in dip.items() if v is not None}) == DipParams()


def test_one_placement_spelling_for_hydrograph():
    """--rotate/--offset (as thermoform and fit-material spell them) give the pose --pose gives."""
    assert pose_from_args(_parse(["hydrograph", "m.obj", "--rotate", "-30,0,10", "--offset", "5,-2,3"])) == \
        pose_from_args(_parse(["hydrograph", "m.obj", "--pose", "-30,0,10,5,-2,3"])) == (-30, 0, 10, 5, -2, 3)
    assert pose_from_args(_parse(["hydrograph", "m.obj", "--offset", "5,-2"])) == (0, 0, 0, 5, -2, 0)
    with pytest.raises(InputError, match="not both"):
        pose_from_args(_parse(["hydrograph", "m.obj", "--pose", "1,0,0,0,0,0", "--rotate", "1,0,0"]))
    with pytest.raises(InputError, match="--offset"):
        pose_from_args(_parse(["hydrograph", "m.obj", "--offset", "1"]))
    for cmd in ("thermoform", "fit-material"):
        a = _parse([cmd, "m", "--rotate", "-90,0,0", "--offset", "-3,4"])
        cls = ThermoformInputs if cmd == "thermoform" else FitInputs
        kw = {"mold_path": "m"} if cmd == "thermoform" else {"measurement_path": "m", "sigma0_steps": 20,
                                                              "hardening_steps": 20}
        got = inputs_from_args(cls, a, **kw)
        assert got.rotate_deg == (-90, 0, 0) and got.offset_mm == (-3, 4)


def _outside(r) -> list:
    """Values just outside Range r (none where r is unbounded)."""
    out = []
    if math.isfinite(r.lo):
        out.append(r.lo if r.lo_open else r.lo - 1)
    if math.isfinite(r.hi):
        out.append(r.hi if r.hi_open else r.hi + 1)
    if r.finite:
        out.append(math.nan)
    return out


THERMOFORM_FIELDS = {f.name for f in dataclasses.fields(ThermoformInputs)}


def _names(message: str, name: str, cli: str | None) -> bool:
    """True when an error message names the option: its spelling or its field name's words."""
    stem = re.sub(r"_(mm|mm2|mm3|pa|mpa|deg|s|c|mm_s|mm_min)$", "", name)
    return bool(cli and cli in message) or any(stem.replace("_", sep) in message for sep in ("_", "-", " "))


VALID = {ThermoformInputs: dict(mold_path="m.obj"), HydrographInputs: dict(model_path="m.obj"),
         DipParams: {}, ThermoformParams: {}, FitInputs: dict(measurement_path="x.csv")}


@pytest.mark.parametrize("cls", list(VALID), ids=lambda c: c.__name__)
def test_validate_rejects_what_the_metadata_range_excludes(cls):
    """Where a field's metadata states a range, validate() rejects a value just outside it
    with a message naming the option (the GUI's spin boxes and --help take the range from
    the metadata: the two must agree)."""
    base = cls(**VALID[cls])
    base.validate()
    checked, missed = 0, []
    for f, opt in options(cls):
        if opt.range is None or (cls is FitInputs and f.name in THERMOFORM_FIELDS):
            continue  # (fit-material's thermoforming fields: ThermoformInputs.validate() judges them)
        is_int = field_type(cls, f.name) is int
        for v in _outside(opt.range):
            if is_int and not (isinstance(v, float) and v.is_integer() or isinstance(v, int)):
                continue
            bad = dataclasses.replace(base, **{f.name: int(v) if is_int else v})
            try:
                bad.validate()
            except InputError as exc:
                if not _names(str(exc), f.name, opt.cli):
                    missed.append(f"{f.name} = {v}: '{exc}' does not name {opt.cli or f.name}")
                checked += 1
            else:
                missed.append(f"{f.name} = {v} ({opt.range.text()}) passes validate()")
    assert not missed, "\n".join(missed)
    assert checked >= 1


def test_help_text_composes_help_unit_and_default():
    assert help_text(ThermoformInputs, "max_area_mm2") == "max triangle area, mm² (2)"
    assert help_text(ThermoformInputs, "contact_stiffness_n_m3") == "k_r, N/m³ (5e8)"
    assert meta(HydrographInputs, "dpi").preview == 50 and default_of(HydrographInputs, "dpi") == 300


def test_an_option_and_its_aliases_fill_one_field():
    """An older spelling (Option.aliases) reaches the same field; --help names the canonical one first."""
    import argparse

    from fabsim.app.cli.options import add_options
    from fabsim.sim.options import option

    @dataclasses.dataclass
    class Placed:
        rotate_deg: tuple = option((0.0, 0.0, 0.0), unit="°", help="RX,RY,RZ ({default})", cli="--rotate",
                                   aliases=("--rotation",), parse=lambda t: tuple(float(v) for v in t.split(",")))

    p = argparse.ArgumentParser()
    add_options(p, Placed)
    assert inputs_from_args(Placed, p.parse_args(["--rotation", "1,2,3"])) == Placed((1.0, 2.0, 3.0))
    assert inputs_from_args(Placed, p.parse_args([])) == Placed()
    assert "--rotate ROTATE, --rotation ROTATE" in p.format_help()

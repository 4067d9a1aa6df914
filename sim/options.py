"""One source of every pipeline option.

Each pipeline's input dataclass declares its fields with `option(...)`: the
field's default plus what a front end needs to offer it — the unit, the valid
range or the choices, a help text, the command-line spelling and its group.
The command line (app/cli/options.py) and the GUI forms (app/gui/panels.py)
read this metadata, so --help, the GUI and the pipeline cannot disagree on a
default. `validate()` of each dataclass stays the judge of a whole set of
inputs (its messages name the option); `Range` here only says which single
values make sense, for spin boxes and for the tests that hold the two together.

    max_area_mm2: float = option(2.0, unit="mm²", range=POSITIVE, help="max triangle area",
                                 cli="--max-area", group="sheet and machine")
"""
from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import MISSING, dataclass
from typing import Any, Callable

import numpy as np

from fabsim.sim import base_cut
from fabsim.sim.errors import InputError

# the key of our metadata in a dataclass field's `metadata` mapping
METADATA_KEY = "fabsim.option"


@dataclass(frozen=True)
class Range:
    """The values an option accepts: lo..hi, each end inclusive unless open.
    An end at ±inf is unbounded; `finite` excludes inf and nan inside."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    finite: bool = True

    def contains(self, value) -> bool:
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if math.isnan(value) or (self.finite and math.isinf(value)):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def text(self) -> str:
        """'> 0', '>= 1', '[0, 0.5]', '[10, 2400]' ..."""
        if math.isinf(self.hi):
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if math.isinf(self.lo):
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"


def between(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Range:
    return Range(lo, hi, lo_open, hi_open)


def at_least(lo: float) -> Range:
    return Range(lo)


POSITIVE = Range(0.0, lo_open=True)                      # a finite number > 0
POSITIVE_OR_INF = Range(0.0, lo_open=True, finite=False)  # > 0, inf allowed (e.g. σ0: elastic)
NON_NEGATIVE = Range(0.0)                                 # a finite number >= 0


@dataclass(frozen=True)
class Option:
    """What a front end needs to offer one input field (the default is the field's).

    unit        the physical unit of the value ('mm', 'Pa', 'mm²', '°', ...; '' for a pure number)
    range       the single values that make sense (Range), or None
    choices     the names allowed for a text option, or None
    help        what the option is, in the thesis' words; '{default}' in it places the
                default (else it is appended: 'help, unit (default)')
    cli         the command-line spelling ('--max-area'), or None: not on the command line
    aliases     further accepted spellings of the same option (older names)
    group       the --help group / GUI section it belongs to
    metavar     the value's placeholder in --help (e.g. 'RX,RY,RZ', 'FILE.json')
    parse       text -> value for options given as text on the command line (comma lists,
                'a4'); raises InputError naming the option. None: argparse's type of the field
    cli_default the default as the command line spells it (for parsed options, e.g. 'a4'), or None
    default_text what --help says the default is where the field's default is None and resolved
                later ('mold top + 5', 'scene default'), or None
    preview     a cheaper value the GUI offers as a named preview preset, or None
    """

    unit: str = ""
    range: Range | None = None
    choices: tuple | None = None
    help: str = ""
    cli: str | None = None
    aliases: tuple = ()
    group: str = ""
    metavar: str | None = None
    parse: Callable[[str], Any] | None = None
    cli_default: str | None = None
    default_text: str | None = None
    preview: Any = None


def option(default=MISSING, *, default_factory=MISSING, **meta) -> Any:
    """A dataclass field whose metadata is an Option(**meta); `default` as in dataclasses.field."""
    if meta.get("choices") is not None:
        meta["choices"] = tuple(meta["choices"])
    opt = Option(**meta)
    return dataclasses.field(default=default, default_factory=default_factory, metadata={METADATA_KEY: opt})


def base_cut_option(group: str, cli: str | None = "--base-cut", prefix: str = "") -> Any:
    """The field of every input that loads a mold: what to do with an open, ragged base
    ('auto', 'off' or a height in mm, as text; sim/base_cut.py), one declaration for all;
    prefix: what the help says first (the scene it is for)."""
    return option(base_cut.BASE_CUT_AUTO, help=prefix + base_cut.BASE_CUT_HELP, cli=cli, metavar="auto|off|MM",
                  parse=base_cut.parse_base_cut, group=group)


def option_of(f: dataclasses.Field) -> Option | None:
    """The field's Option, or None for a field declared without `option`."""
    return f.metadata.get(METADATA_KEY)


def options(cls) -> list[tuple[dataclasses.Field, Option]]:
    """(field, Option) of every field of dataclass `cls` declared with `option`, in declaration order."""
    return [(f, option_of(f)) for f in dataclasses.fields(cls) if option_of(f) is not None]


def field_named(cls, name: str) -> dataclasses.Field:
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def default_of(cls, name: str):
    """The default value of field `name` of dataclass `cls` (a fresh one for a default_factory)."""
    f = field_named(cls, name)
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise KeyError(f"{cls.__name__}.{name} has no default")


def meta(cls, name: str) -> Option:
    """The Option of field `name` of `cls`."""
    opt = option_of(field_named(cls, name))
    if opt is None:
        raise KeyError(f"{cls.__name__}.{name} is not declared with option()")
    return opt


def option_name(cls, name: str) -> str:
    """What an error calls field `name` of `cls`: its command-line spelling ('--max-area'),
    or the field name where it has none (a setting of the GUI or a project file only)."""
    f = field_named(cls, name)
    opt = option_of(f)
    return opt.cli if opt is not None and opt.cli else name


def format_value(value) -> str:
    """A default as --help and the GUI show it: 2.0 -> '2', 5e8 -> '5e+08', (0, 0, 0) -> '0,0,0'."""
    if isinstance(value, bool) or value is None:
        return str(value).lower() if isinstance(value, bool) else "none"
    if isinstance(value, float):
        text = f"{value:g}"
        if "e" in text:  # 5e+08 -> 5e8, 1e-06 -> 1e-6
            mantissa, exponent = text.split("e")
            text = f"{mantissa}e{int(exponent)}"
        return text
    if isinstance(value, (tuple, list)):
        return ",".join(format_value(v) for v in value)
    return str(value)


def plain_decimal(value) -> str:
    """A finite number as positional decimal digits, every digit kept (5e-05 -> '0.00005',
    1e20 -> '100000000000000000000'): for switch strings and command lines whose parsers
    read digits and '.' only. Triangle reads `a5e-05` as area 5 and then switch `e`,
    so an exponent there silently changes the mesh. ValueError for inf and nan."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{value} has no decimal digits")
    return np.format_float_positional(value, trim="-")


def default_text(cls, name: str) -> str:
    """What the default of field `name` is, as --help and the GUI's tooltips say it."""
    opt = meta(cls, name)
    if opt.default_text is not None:
        return opt.default_text
    if opt.cli_default is not None:
        return opt.cli_default
    return format_value(default_of(cls, name))


def help_text(cls, name: str, show_default: bool = True) -> str:
    """The option's help line: 'help, unit (default)', or the help with {default} filled in."""
    opt = meta(cls, name)
    d = default_text(cls, name)
    if "{default}" in opt.help:
        return opt.help.replace("{default}", d)
    unit = f", {opt.unit}" if opt.unit else ""
    return f"{opt.help}{unit} ({d})" if show_default else f"{opt.help}{unit}"


def parse_floats(text: str, n: int, what: str) -> tuple[float, ...]:
    """'a,b,c' -> n finite floats; InputError naming `what` (the option) otherwise."""
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(None, f"{what} must be {n} comma-separated numbers (got '{text}')") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(None, f"{what} must be {n} comma-separated finite numbers (got '{text}')")
    return vals


def comma_floats(n: int, what: str) -> Callable[[str], tuple[float, ...]]:
    """An Option.parse for a comma list of n numbers given as option `what`."""
    def parse(text: str) -> tuple[float, ...]:
        return parse_floats(text, n, what)
    parse.__doc__ = f"{what}: {n} comma-separated numbers -> tuple"
    return parse


def same_option(cls, name: str, default=MISSING, **changes) -> Any:
    """A field that is option `name` of dataclass `cls` again (same default, unit, range, help,
    spelling), with `changes` to its Option and, if given, another default: for a pipeline
    whose input shares another's (fit-material runs thermoforming)."""
    f = field_named(cls, name)
    opt = dataclasses.replace(option_of(f), **changes)
    if default is MISSING:
        return dataclasses.field(default=f.default, default_factory=f.default_factory, metadata={METADATA_KEY: opt})
    return dataclasses.field(default=default, metadata={METADATA_KEY: opt})


def field_type(cls, name: str):
    """int, float, str or bool: the type of field `name` of dataclass `cls` with None taken
    out of an Optional; None for other types (tuples, lists, dicts)."""
    hint = typing.get_type_hints(cls)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return args[0] if args[0] in (bool, int, float, str) else None


def preview_preset(cls) -> dict:
    """{field name: value} of the cheaper values a GUI offers as its preview preset (Option.preview)."""
    return {f.name: opt.preview for f, opt in options(cls) if opt.preview is not None}


def pipeline_preset(cls) -> dict:
    """{field name: default} of the fields the preview preset changes: the pipeline's own values."""
    return {name: default_of(cls, name) for name in preview_preset(cls)}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def value_problem(cls, name: str, value) -> str | None:
    """Why `value` (as JSON gives it: a list for a tuple) cannot be field `name` of dataclass
    `cls`, from the field's declaration alone: its type (None only where the field may be
    None), its Range (finite numbers where it has none), its choices, a tuple's length;
    None when it can. For stored settings (a project file) that never went through the
    command line's parser or the GUI's spin boxes; `cls.validate()` still judges the whole set."""
    hint = typing.get_type_hints(cls)[name]
    args = typing.get_args(hint)
    optional = type(None) in args
    kind = next((a for a in args if a is not type(None)), hint) if args and optional else hint
    if value is None:
        return None if optional or default_of(cls, name) is None else "is not set (null)"
    opt = option_of(field_named(cls, name)) or Option()
    default = default_of(cls, name)
    base = typing.get_origin(kind) or kind
    if base is tuple or isinstance(default, tuple):
        items = typing.get_args(kind)
        n = len(items) if items and Ellipsis not in items else (len(default) if isinstance(default, tuple) else None)
        if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n):
            return f"is not {n or 'a list of'} numbers"
        if not all(_is_number(v) and math.isfinite(v) for v in value):
            return f"is not {n or 'a list of'} finite numbers"
        return None
    if base is bool:
        return None if isinstance(value, bool) else "is not true or false"
    if base is str:
        if not isinstance(value, str):
            return "is not a text"
        if opt.choices is not None and value not in opt.choices:
            return f"is not one of {', '.join(map(str, opt.choices))}"
        return None
    if base is int and not (isinstance(value, int) and not isinstance(value, bool)):
        return "is not a whole number"
    if base is float and not _is_number(value):
        return "is not a number"
    if base in (int, float):
        if opt.range is None:
            return None if Range().contains(value) else "is not a finite number"
        return None if opt.range.contains(value) else f"is out of range (valid: {opt.range.text()})"
    return None

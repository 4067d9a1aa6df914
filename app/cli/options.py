"""Command-line options built from a pipeline's input dataclass (sim/options.py).

`add_options(parser, ThermoformInputs)` adds one option per field that has a
command-line spelling, in the field's group, with its default, choices, unit
and help from the field's metadata; `inputs_from_args(ThermoformInputs, args)`
builds the input record back from the parsed arguments. An option's dest is its
field's name, so the two meet without a table of names in between.
"""
from __future__ import annotations

import argparse
import dataclasses

from fabsim.sim.options import Option, default_of, field_type, format_value, help_text, options

def option_help(cls, f: dataclasses.Field, opt: Option) -> str:
    """--help text of field `f`: flags and options without a stated default show no default."""
    d = default_of(cls, f.name)
    shown = not (isinstance(d, bool) or (d is None and opt.default_text is None))
    return help_text(cls, f.name, show_default=shown).replace("%", "%%")


def add_option(group, cls, f: dataclasses.Field, opt: Option, argtype=None, help: str | None = None,
               given_only: bool = False) -> None:
    """Add field `f` of `cls` to an argparse parser or group as option opt.cli (and its aliases).

    bool fields are flags: store_true for a False default, store_false for a True
    one (--no-preview); comma lists and other parsed text keep their text
    (inputs_from_args parses it, so a bad value is one InputError naming the option).
    given_only: the parsed value is None unless the option is given (--help still shows
    the dataclass' default), for commands that fill the rest from elsewhere (a report)."""
    names = (opt.cli, *opt.aliases)
    d = default_of(cls, f.name)
    kw = dict(dest=f.name, help=option_help(cls, f, opt) if help is None else help.replace("%", "%%"))
    if isinstance(d, bool):
        group.add_argument(*names, action="store_false" if d else "store_true", **kw)
        return
    if given_only:
        kw.update(default=None, type=argtype or field_type(cls, f.name) or str)
    elif opt.parse is not None:
        kw.update(default=opt.cli_default if opt.cli_default is not None else format_value(d), type=argtype or str)
    else:
        kw.update(default=d, type=argtype or field_type(cls, f.name) or str)
    if opt.choices is not None:
        kw["choices"] = list(opt.choices)
    else:
        kw["metavar"] = opt.metavar or opt.cli.lstrip("-").replace("-", "_").upper()
    group.add_argument(*names, **kw)


def add_options(parser: argparse.ArgumentParser, cls, only=None, skip=(), argtypes=None, helps=None,
                groups: dict | None = None, given_only: bool = False) -> dict:
    """Add every field of dataclass `cls` with a command-line spelling to `parser`, each in
    the argument group its metadata names (created once: pass the returned `groups` on to
    add a second dataclass's options to the same groups).

    only      field names to add (None: all); skip: field names to leave out
    argtypes  {field name: argparse type} where the command line wants its own parser
    helps     {field name: help text} where the command line says more than the metadata
    given_only  every value None unless given (see add_option)
    Returns {group title: argparse group}."""
    groups = {} if groups is None else groups
    argtypes, helps = argtypes or {}, helps or {}
    for f, opt in options(cls):
        if opt.cli is None or f.name in skip or (only is not None and f.name not in only):
            continue
        if opt.group and opt.group not in groups:
            groups[opt.group] = parser.add_argument_group(opt.group)
        add_option(groups.get(opt.group, parser), cls, f, opt, argtypes.get(f.name), helps.get(f.name), given_only)
    return groups


def option_values(cls, args: argparse.Namespace, names=None) -> dict:
    """{field name: value} of the fields of `cls` found in `args` (parsed text parsed), or only `names`."""
    out = {}
    for f, opt in options(cls):
        if (names is not None and f.name not in names) or not hasattr(args, f.name):
            continue
        v = getattr(args, f.name)
        out[f.name] = opt.parse(v) if opt.parse is not None and isinstance(v, str) else v
    return out


def inputs_from_args(cls, args: argparse.Namespace, **given):
    """The input record `cls(...)` from parsed arguments: each field from `args` where it is
    there (parsed by its Option.parse), `given` fields (positionals, derived values) as given,
    the rest at their defaults."""
    kw = option_values(cls, args)
    kw.update(given)
    return cls(**kw)


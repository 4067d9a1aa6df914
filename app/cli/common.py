"""What every `fabsim` command shares: the one-line error parser, the progress line,
the common options (--out, --quiet, --json, --threads) and the closing line of a
run (the pipelines' own options: app/cli/options.py). Exit codes: 2 bad input, 130 cancelled."""
from __future__ import annotations

import argparse
import re
import json
import sys
import time
from pathlib import Path
from fabsim.sim.appearance_images import stats_line


EXIT_BAD_INPUT = 2
EXIT_CANCELLED = 130


def threads_option(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of threads >= 1, got '{text}'") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of threads >= 1, got '{text}'")
    return n


class OneLineParser(argparse.ArgumentParser):
    """argparse with the house rule for bad options: one line on stderr, exit 2
    (argparse's own error prints the usage block first). Subcommands inherit it.

    A negative number in exponent form (`--work-z -1e3`) is a value too: argparse's
    own pattern knows only -12 and -1.5 and took it for an unknown option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str):
        cmd = self.prog[len("fabsim "):] if self.prog.startswith("fabsim ") else self.prog
        self.exit(EXIT_BAD_INPUT, f"fabsim: error: {cmd}: {' '.join(message.split())} (see {self.prog} --help)\n")


def float_or_inf(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text}") from None


class ProgressPrinter:
    """Progress on stderr: one updating line on a terminal, a line per 10 % otherwise."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.t0 = time.perf_counter()

    def __call__(self, fraction: float, message: str) -> None:
        # nothing before the inputs are loaded: a bad input must give exactly
        # one line on stderr, the error
        if self.quiet or fraction <= 0.0:
            return
        pct = int(100 * max(0.0, min(1.0, fraction)))
        elapsed = time.perf_counter() - self.t0
        if self.tty:
            sys.stderr.write(f"\r[{pct:3d} %  {elapsed:6.1f} s] {message[:70]:<70}")
            if fraction >= 1.0:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif pct // 10 != self.last_decile:
            self.last_decile = pct // 10
            sys.stderr.write(f"[{pct:3d} %  {elapsed:6.1f} s] {message}\n")


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=None, help="output folder (default: out/<command>)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print report.json to stdout too")
    p.add_argument("--threads", type=threads_option, default=None, help="cap the native threads (default: all cores)")


def finish(report: dict, out_dir: Path, args) -> int:
    if args.json:
        print(json.dumps(report, indent=2))
    if not args.quiet:
        t = report["timings_s"]["total"]
        sys.stderr.write(f"fabsim: {report['pipeline']} done in {t:.1f} s; results in {out_dir}\n")
        if report.get("appearance"):  # the per-texel bake (side_by_side.png)
            sys.stderr.write(f"fabsim: predicted appearance: {stats_line(report['appearance'])}\n")
        for w in report.get("warnings", []):
            sys.stderr.write(f"fabsim: warning: {w}\n")
    return 0

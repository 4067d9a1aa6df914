"""Resource guards: a run whose largest arrays cannot fit is refused before they exist.

Each pipeline's input validation estimates, from its options, the size of its
largest arrays (sheet and film triangles, SDF voxels, pattern pixels, tracked
film particles, drop triangles, fit-material runs) as `Need`s and calls `check`.
The estimates are deliberately rough (a factor of two either way): they exist
to turn an option a thousand times too fine into one line instead of an
allocation the kernel kills after minutes, not to predict the footprint.

Limits (README, "Resource limits"):
- memory: the needs together may use at most MEMORY_FRACTION of the memory the
  kernel says is available now (/proc/meminfo MemAvailable; os.sysconf where
  there is no /proc); where neither tells, only the count limit applies;
- counts: no array may index more than INDEX_LIMIT elements (the native core
  indexes vertices, faces, voxels and pixels with 32-bit integers);
- images: a texture may have at most IMAGE_MAX_PIXELS pixels, checked from its
  header before it is decoded (image_pixels_ok).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

from fabsim.sim.errors import InputError

# share of the available memory a run may plan to use (the rest: Python, the
# libraries, the arrays no estimate counts, and the other programs)
MEMORY_FRACTION = 0.75
INDEX_LIMIT = 2**31 - 1
# 8192 x 8192: a texture larger than that prints no finer than the 2400 DPI
# pattern a 130 mm sheet has room for, and it stays under PIL's own bomb warning
IMAGE_MAX_PIXELS = 8192 * 8192


@dataclass(frozen=True)
class Need:
    """One large array (or family of arrays) a run will allocate.

    what       what it is and the options it follows from, as the user types them
               ('the sheet mesh (--max-area 0.0001 mm² over --work-area 110 mm)')
    count      how many elements (estimate)
    unit       what an element is ('triangles', 'voxels', 'pixels', ...)
    bytes_per  bytes per element over every array that scales with it (estimate)
    indexed    False where the core never indexes the elements with 32-bit integers
    """

    what: str
    count: float
    unit: str
    bytes_per: float
    indexed: bool = True

    @property
    def bytes(self) -> float:
        return self.count * self.bytes_per


def available_memory_bytes() -> int | None:
    """The memory the kernel can give a process now, in bytes, or None where it does not say."""
    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def format_bytes(n: float) -> str:
    """'512 MB', '3.1 GB', '4.6e+05 GB'."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            v = n / size
            return f"{v:.2g} {unit}" if v < 10 else f"{v:.0f} {unit}" if v < 1e4 else f"{v:.2g} {unit}"
    return f"{n:.0f} B"


def format_count(n: float) -> str:
    """12345 -> '12345', 2.4e8 -> '2.4e+08'."""
    return f"{n:.0f}" if n < 1e6 else f"{n:.2g}"


def check(needs, available: int | None = None) -> None:
    """InputError (one line: the estimate and the limit) when a need indexes more than
    INDEX_LIMIT elements, or all of them together exceed MEMORY_FRACTION of the
    available memory. `available`: bytes (default: available_memory_bytes())."""
    needs = [n for n in needs if n is not None]
    for n in needs:
        if not math.isfinite(n.count) or (n.indexed and n.count > INDEX_LIMIT):
            raise InputError(None, f"{n.what} would have about {format_count(n.count)} {n.unit}, over the limit of "
                                   f"{INDEX_LIMIT} (the native core's 32-bit indices)")
    if available is None:
        available = available_memory_bytes()
    if available is None or not needs:
        return
    limit = MEMORY_FRACTION * available
    total = sum(n.bytes for n in needs)
    if total <= limit:
        return
    big = max(needs, key=lambda n: n.bytes)
    rest = f" ({format_bytes(total)} with the rest of the run)" if total > 1.05 * big.bytes else ""
    raise InputError(None, f"{big.what} would need about {format_bytes(big.bytes)} of memory for about "
                           f"{format_count(big.count)} {big.unit}{rest}, over the limit of {format_bytes(limit)} "
                           f"({MEMORY_FRACTION:.0%} of the {format_bytes(available)} available)")


def image_pixels_ok(path, width: int, height: int) -> None:
    """InputError naming the image file when its header declares more than
    IMAGE_MAX_PIXELS pixels (before the pixels are decoded)."""
    n = int(width) * int(height)
    if n > IMAGE_MAX_PIXELS:
        raise InputError(path, f"image of {width} x {height} pixels ({n / 1e6:.0f} Mpx) is over the limit of "
                               f"{IMAGE_MAX_PIXELS / 1e6:.0f} Mpx (8192 x 8192); scale it down")

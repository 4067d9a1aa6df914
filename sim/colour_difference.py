"""Colour difference between a target and a predicted appearance: CIEDE2000.

ΔE00 (Sharma, Wu & Dalal 2005) is computed by colour-science
(`colour.difference.delta_E_CIE2000`, kL = kC = kH = 1) on CIELAB under D65
(sRGB's white, 2° observer). About 1 is the smallest difference a viewer sees
side by side, 2 is just noticeable on a print, above 5 the colours are clearly
different: the report counts the share above JUST_NOTICEABLE and CLEARLY_DIFFERENT.
"""
from __future__ import annotations

import numpy as np

JUST_NOTICEABLE_DELTA_E = 2.0
CLEARLY_DIFFERENT_DELTA_E = 5.0
# the histogram's bins of ΔE00; the last one is open (everything above 30 counts there)
HISTOGRAM_EDGES = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0, float("inf"))


def srgb_to_lab(rgb01: np.ndarray) -> np.ndarray:
    """(…,3) sRGB in [0,1] (gamma-encoded) -> (…,3) CIELAB L* a* b* under D65."""
    # colour-science takes ~1.2 s to import: only runs that bake pay for it, not every command
    from colour.models import XYZ_to_Lab, sRGB_to_XYZ

    return XYZ_to_Lab(sRGB_to_XYZ(np.asarray(rgb01, dtype=np.float64)))


def ciede2000(lab_a: np.ndarray, lab_b: np.ndarray) -> np.ndarray:
    """ΔE00 between CIELAB colours (…,3) and (…,3): (…) float64."""
    from colour.difference import delta_E_CIE2000  # (lazily, as in srgb_to_lab)

    return np.asarray(delta_E_CIE2000(np.asarray(lab_a, dtype=np.float64), np.asarray(lab_b, dtype=np.float64)),
                      dtype=np.float64)


def delta_e_srgb(rgb_a01: np.ndarray, rgb_b01: np.ndarray) -> np.ndarray:
    """ΔE00 between sRGB colours (…,3) in [0,1]: (…) float64."""
    return ciede2000(srgb_to_lab(rgb_a01), srgb_to_lab(rgb_b01))


def delta_e_stats(delta_e: np.ndarray) -> dict:
    """Statistics of ΔE00 values (any shape; NaN are left out: no target or not reached).

    Returns {"samples", "mean", "median", "p95", "max", "share_above_2",
    "share_above_5" (fractions in [0,1] of the samples), "histogram": {"edges",
    "counts"}}; the figures are None when there is no sample.
    """
    v = np.asarray(delta_e, dtype=np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    edges = list(HISTOGRAM_EDGES)
    # bin i holds edges[i] <= ΔE < edges[i+1]
    counts = np.bincount(np.searchsorted(np.array(edges[1:-1]), v, side="right"), minlength=len(edges) - 1)
    stats = {"samples": int(v.size), "mean": None, "median": None, "p95": None, "max": None,
             "share_above_2": None, "share_above_5": None,
             "histogram": {"edges": [e if np.isfinite(e) else None for e in edges],
                           "counts": [int(c) for c in counts]}}
    if v.size:
        stats.update({"mean": float(v.mean()), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                      "max": float(v.max()), "share_above_2": float((v > JUST_NOTICEABLE_DELTA_E).mean()),
                      "share_above_5": float((v > CLEARLY_DIFFERENT_DELTA_E).mean())})
    return stats

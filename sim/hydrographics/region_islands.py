"""Regions of a multi-immersion labelling (issue 21): the connected patches of
triangles one dip prints, the minimum region area, and the figures an artist
reads off a segmentation (regions, islands, seam length, worst stretch).

A region is a maximal set of triangles with the same label joined across
shared edges. An island is a region smaller than the minimum area: smaller
than the seam band itself (H = 5 mm each side), it is all blend and no print.
`merge_small_regions` gives each island, smallest first, to the neighbouring
label that prints it at the least energy (data term plus the seam left around
it, sim/hydrographics/region_labelling), among the labels that reach all of
it; an island no neighbour reaches stays and is counted.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def regions_of(labels: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(F,) region id per triangle (0..R-1, -1 where labels is -1).

    labels (F,) int, pairs (E,2) triangles sharing an edge."""
    labels = np.asarray(labels)
    n = len(labels)
    same = (labels[pairs[:, 0]] == labels[pairs[:, 1]]) & (labels[pairs[:, 0]] >= 0)
    p = pairs[same]
    g = sp.csr_matrix((np.ones(len(p), dtype=np.int8), (p[:, 0], p[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    got = labels >= 0
    out = np.full(n, -1)
    _, out[got] = np.unique(comp[got], return_inverse=True)
    return out


def _merge_target(members: np.ndarray, region: np.ndarray, r: int, labels: np.ndarray, data: np.ndarray,
                  pairs: np.ndarray, seam: np.ndarray) -> int | None:
    """The label that takes region r at least energy among its neighbours' labels reaching
    all of it, or None."""
    on_a, on_b = region[pairs[:, 0]] == r, region[pairs[:, 1]] == r
    border = on_a ^ on_b
    other = np.where(on_a[border], pairs[border, 1], pairs[border, 0])
    other_label = labels[other]
    best, best_e = None, np.inf
    for lab in np.unique(other_label[other_label >= 0]):
        e_data = float(data[lab, members].sum())
        if not np.isfinite(e_data):
            continue
        e = e_data + float(seam[border][(other_label != lab) & (other_label >= 0)].sum())
        if e < best_e:
            best, best_e = int(lab), e
    return best


def merge_small_regions(labels: np.ndarray, data: np.ndarray, pairs: np.ndarray, seam: np.ndarray,
                        face_area: np.ndarray, min_area_mm2: float) -> tuple[np.ndarray, int]:
    """Islands (regions under min_area_mm2) merged into their best neighbour (module doc).

    labels (F,), data (k,F) mm² (inf: unreachable), pairs (E,2), seam (E,) mm²,
    face_area (F,) mm². Returns (labels, number of islands merged)."""
    labels = np.asarray(labels).copy()
    merged = 0
    stuck: set = set()
    while True:
        region = regions_of(labels, pairs)
        n = int(region.max()) + 1 if (region >= 0).any() else 0
        area = np.bincount(region[region >= 0], weights=face_area[region >= 0], minlength=n)
        # a stuck island is known by its smallest triangle id (region ids change between rounds)
        first = np.full(n, len(labels))
        np.minimum.at(first, region[region >= 0], np.flatnonzero(region >= 0))
        small = [r for r in np.argsort(area, kind="stable") if area[r] < min_area_mm2 and int(first[r]) not in stuck]
        if not small:
            return labels, merged
        r = int(small[0])
        members = np.flatnonzero(region == r)
        target = _merge_target(members, region, r, labels, data, pairs, seam)
        if target is None:
            stuck.add(int(first[r]))
            continue
        labels[members] = target
        merged += 1


def region_report(labels: np.ndarray, pairs: np.ndarray, length: np.ndarray, face_area: np.ndarray,
                  face_stretch: np.ndarray, min_area_mm2: float) -> dict:
    """The figures of a labelling: regions, islands (under min_area_mm2: how many, their
    area, how many border unreached surface), total seam length (mm, shared edges
    between two different labels), per region its label K (1-based), area and worst
    σ1, and the unreached area (mm², label -1).

    labels (F,), pairs (E,2), length (E,) mm, face_area (F,) mm², face_stretch (k,F)."""
    region = regions_of(labels, pairs)
    n = int(region.max()) + 1 if (region >= 0).any() else 0
    got = region >= 0
    area = np.bincount(region[got], weights=face_area[got], minlength=n)
    s = np.where(got, face_stretch[np.maximum(labels, 0), np.arange(len(labels))], np.nan)
    worst = np.full(n, -np.inf)
    np.maximum.at(worst, region[got], np.where(np.isfinite(s[got]), s[got], -np.inf))
    lab = np.zeros(n, dtype=np.int64)
    lab[region[got]] = labels[got]
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    small = area < min_area_mm2
    # islands bordering surface no dip reaches: the fringe of a hollow only one film gets into
    ra, rb = region[pairs[:, 0]], region[pairs[:, 1]]
    at_unreached = np.zeros(n, dtype=bool)
    at_unreached[ra[(ra >= 0) & (rb < 0)]] = True
    at_unreached[rb[(rb >= 0) & (ra < 0)]] = True
    per = [{"k": int(lab[r]) + 1, "area_mm2": float(area[r]),
            "worst_stretch": float(worst[r]) if np.isfinite(worst[r]) else None}
           for r in np.argsort(-area, kind="stable")]
    return {"regions": n, "islands": int(np.count_nonzero(small)), "island_area_mm2": float(area[small].sum()),
            "islands_next_to_unreached": int(np.count_nonzero(small & at_unreached)),
            "seam_length_mm": float(length[(a != b) & (a >= 0) & (b >= 0)].sum()),
            "unreached_area_mm2": float(face_area[~got].sum()), "per_region": per}

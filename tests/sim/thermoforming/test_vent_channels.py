"""Vent channels under overhangs and vents kept in their pocket (thesis §4.4.3, Fig 4.11).

The failure seen on Bob (issue 16): pockets under a chin and a tail, where the
channel straight down from the fine hole's end breaks out through the
underside, so the vent was either left for the user or moved up to 15 mm, off
its pocket, where it vented nothing. On a table-shaped mold (a pillar under a
wider disc, tests/molds.py), checked against the analytic distance:

- a vent on the disc's underside: straight down leaves the solid; the routed
  channel bends once into the pillar and stays 0.9 radii inside all the way to
  the base; the drilled mold is watertight, one tunnel more, and loses the
  channel's volume;
- a vent whose own point cannot be drilled moves only to a point under its
  pocket; with none drillable there it stays put, undrilled, and says where;
- a vent proposed again where one is already open is not added twice, and
  each pocket left is reported with where, how much air and why.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from tests import molds
from fabsim.sim.thermoforming.mold_sdf import mold_bvh
from fabsim.sim.thermoforming.vent_channels import CLEARANCE, ChannelRouter, vertical_clear
from fabsim.sim.thermoforming.vented_vacuum import pockets_left, vents_worth_a_pass
from fabsim.sim.thermoforming.vents import Vent, VentSizes, drill, make_drillable, vented_mold

R_PILLAR, HEIGHT, R_TOP, TOP = 6.0, 20.0, 14.0, 8.0
SIZES = VentSizes()
R2 = 0.5 * SIZES.channel_diameter_mm


def table(top: float = TOP):
    tm = molds.to_trimesh(molds.table_solid(R_PILLAR, HEIGHT, R_TOP, top))
    mold = SimpleNamespace(vertices=np.asarray(tm.vertices), faces=np.asarray(tm.faces))
    return mold, mold_bvh(mold.vertices, mold.faces), tm


def polyline_samples(chan: np.ndarray, step: float = 0.1) -> np.ndarray:
    pts = [a + t * (b - a) for a, b in zip(chan[:-1], chan[1:])
           for t in np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / step)))]
    return np.array(pts)


def test_under_the_overhang_the_channel_bends_into_the_pillar():
    mold, bvh, tm = table()
    p, n = np.array([10.0, 0.0, HEIGHT]), np.array([0.0, 0.0, -1.0])   # the disc's underside, 4 mm out
    end = p - SIZES.surface_depth_mm * n
    # the thesis' vertical channel: out through the underside it starts from
    below = np.c_[np.full(50, end[0]), np.full(50, end[1]), np.linspace(end[2] - R2, 0.0, 50)]
    assert molds.sd_table(below, R_PILLAR, HEIGHT, R_TOP, TOP).max() > 0.0
    assert not vertical_clear(bvh, end, 0.0, R2)
    chan, why = drill(bvh, ChannelRouter(bvh, mold.vertices, R2), p, n, SIZES)
    assert why == "" and chan.shape == (3, 3)
    assert np.allclose(chan[0], end) and chan[-1][2] == pytest.approx(0.0)
    # one level leg into the pillar, then straight down it
    assert chan[1][2] <= end[2] + 1e-9 and np.allclose(chan[1][:2], chan[2][:2])
    assert np.hypot(*chan[2][:2]) <= R_PILLAR - CLEARANCE * R2 + 0.1
    # clear of the surface all the way, by the analytic distance (past the leg's first radius)
    s = polyline_samples(chan)
    s = s[(np.linalg.norm(s - end, axis=1) >= R2) & (s[:, 2] >= R2)]
    assert molds.sd_table(s, R_PILLAR, HEIGHT, R_TOP, TOP).max() <= -CLEARANCE * R2 + 0.02
    # drilled: watertight, one tunnel, the volume of fine hole + legs (elbow overlaps aside)
    vent = make_drillable(mold, bvh, Vent(p, n, "under the disc"), SIZES)
    assert vent.drillable and vent.moved_mm == 0.0 and "bent" in vent.note
    v, f, stats = vented_mold(mold, [vent], SIZES)
    out = trimesh.Trimesh(v, f, process=True)
    assert out.is_watertight and out.is_volume and out.euler_number == tm.euler_number - 2
    legs = np.linalg.norm(np.diff(chan, axis=0), axis=1).sum()
    nominal = np.pi * (0.5 * SIZES.surface_diameter_mm) ** 2 * SIZES.surface_depth_mm + np.pi * R2 ** 2 * legs
    assert stats["volume_mm3"] - stats["vented_volume_mm3"] == pytest.approx(nominal, rel=0.05)


def test_a_vent_moves_only_within_its_pocket():
    """A thin disc (2 mm, under the fine hole's 3 mm): no vent can be drilled on
    its underside. A pocket covering only that underside keeps its vent where it
    is, undrilled, saying where; one that also covers the pillar gets its vent
    moved onto the pillar, to the nearest of its own points."""
    mold, bvh, _ = table(top=2.0)
    p, n = np.array([10.0, 0.0, HEIGHT]), np.array([0.0, 0.0, -1.0])
    ang = np.linspace(0.0, 0.5, 12)
    under_disc = np.c_[11.0 * np.cos(ang), 11.0 * np.sin(ang), np.full(12, HEIGHT - 0.2)]
    lone = make_drillable(mold, bvh, Vent(p.copy(), n, "air pocket 1"), SIZES, footprint=under_disc)
    assert not lone.drillable and lone.moved_mm == 0.0 and np.allclose(lone.position_mm, p)
    assert "(10.0, 0.0, 20.0)" in lone.note and "by hand" in lone.note and "fine hole" in lone.note
    # the pocket reaches down the pillar's side
    on_pillar = np.c_[np.full(5, R_PILLAR + 0.3), np.zeros(5), np.linspace(12.0, 18.0, 5)]
    moved = make_drillable(mold, bvh, Vent(p.copy(), n, "air pocket 2"), SIZES,
                           footprint=np.vstack([under_disc, on_pillar]))
    assert moved.drillable and "within its pocket" in moved.note
    assert np.allclose(moved.position_mm, [R_PILLAR, 0.0, 18.0], atol=0.05)
    assert moved.moved_mm == pytest.approx(np.hypot(10.0 - R_PILLAR, 2.0), abs=0.05)


def test_a_vent_already_open_is_not_proposed_again():
    mold, bvh, _ = table()
    router = ChannelRouter(bvh, mold.vertices, R2)
    here = Vent(np.array([R_PILLAR, 0.0, 10.0]), np.array([1.0, 0.0, 0.0]), "air pocket 1")
    here.channel_mm, _ = drill(bvh, router, here.position_mm, here.normal, SIZES)
    again = Vent(np.array([R_PILLAR, 0.5, 10.5]), np.array([1.0, 0.0, 0.0]), "air pocket 7")
    new = Vent(np.array([-R_PILLAR, 0.0, 10.0]), np.array([-1.0, 0.0, 0.0]), "air pocket 8")
    stuck = Vent(np.array([0.0, -R_PILLAR, 10.0]), np.array([0.0, -1.0, 0.0]), "air pocket 9", drillable=False,
                 note="place this vent by hand")
    extra, why = vents_worth_a_pass([again, new, stuck], [here], reach_mm=2.0)
    assert extra == [new]
    assert "(6.0, 0.0, 10.0)" in why[0] and why[1] == "" and "place this vent by hand" in why[2]


def test_each_pocket_left_says_where_how_much_and_why():
    """The report's pockets_left: every pocket the last pass left above the
    threshold, at the sheet's point over its thickest air, with its reason; the
    one under the threshold is not listed."""
    nodes = [SimpleNamespace(id=i, last_position=np.array([float(i), 2.0, 3.0])) for i in (4, 5, 6)]
    info = {"trapped_at_end": [{"pocket": 4, "air_volume_mm3": 9.3}, {"pocket": 5, "air_volume_mm3": 0.4},
                               {"pocket": 6, "air_volume_mm3": 2.5}]}
    proposed = [Vent(np.array([4.0, 2.0, 2.0]), np.array([0.0, 0.0, 1.0]), "air pocket 4") for _ in nodes]
    why = ["no vent can be drilled under it: place this vent by hand", "", ""]
    left = pockets_left(nodes, info, proposed, why, thr=1.0, last=True)
    assert [p["pocket"] for p in left] == [4, 6]
    assert left[0]["position_mm"] == [4.0, 2.0, 3.0] and left[0]["air_volume_mm3"] == 9.3
    assert left[0]["why"] == why[0]
    assert "(4.0, 2.0, 2.0)" in left[1]["why"] and "not checked" in left[1]["why"]
    # not the last pass: a new vent goes in and another pass follows, nothing to explain yet
    assert [p["why"] for p in pockets_left(nodes, info, proposed, why, thr=1.0, last=False)] == [why[0], ""]

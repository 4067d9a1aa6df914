"""Water drops (thesis §2.5): the crowd scenes run end to end with the operators they need
(report.operators), keep every drop a closed manifold and their volumes, and do what the
scene is for: beads on a 180° leaf, rain that merges, slides and drips off a tilted plate."""
import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets


@pytest.fixture(autouse=True)
def one_thread():
    _core.set_num_threads(1)


def test_lotus_leaf_drops_bead_up_and_merge():
    r = droplets(DropletInputs(scene="lotus-leaf", drops=4, frames=80, edge_length=0.15))
    d = r.report.data
    e = d["error"]
    assert d["inputs"]["receding_angle"] == 180.0 and d["inputs"]["advancing_angle"] == 180.0
    assert e["contact_angle_measured_mean_deg"] > 150          # against 180° (sessile at 90° gives ~90)
    assert d["topology"]["merges"] >= 1 and e["final_drops"] < 4
    assert e["non_manifold_edges"] == 0 and e["volume_relative_drift_final"] < 1e-3
    assert "contact_angle" in d["operators"]["used"] and "merging" in d["operators"]["used"]


def test_rain_on_glass_spawns_merges_slides_and_drips_off():
    r = droplets(DropletInputs(scene="rain-on-glass", drops=12, frames=60, edge_length=0.15))
    d = r.report.data
    e = d["error"]
    assert e["spawned"] > 0 and d["topology"]["merges"] >= 1 and e["dripped_off"] >= 1
    drops = np.asarray(r.history["drops"])
    assert drops.max() > drops[0]                                # rain arrives over time
    assert e["non_manifold_edges"] == 0 and e["volume_relative_drift_final"] < 1e-3
    assert d["operators"]["used"]["solid_contact"].startswith("projection")

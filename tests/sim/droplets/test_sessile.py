"""Water drops (thesis ch. 2): a drop at rest on a plane (contact angle, eq 2.8), volume
correction (§2.3.4), mesh health after every step, convergence under refinement, CLI.

Gravity is off, so the rest shape is a spherical cap of the drop's volume with the target
contact angle: the analytic reference for the angle (sphere fit of the free surface), the
height h = R(1 − cos θ) and the base radius a = R sin θ.
"""
import json

import numpy as np
import pytest

from fabsim import _core
from fabsim.sim.droplets.inputs import DropletInputs
from fabsim.sim.droplets.simulation import droplets
from fabsim.sim.droplets.shapes import cap_mesh, fit_sphere, spherical_cap

_runs = {}


def sessile(angle, edge=0.1, frames=300, **kw):
    key = (angle, edge, frames, tuple(sorted(kw.items())))
    if key not in _runs:
        _core.set_num_threads(1)
        _runs[key] = droplets(DropletInputs(scene="sessile", contact_angle=angle, edge_length=edge,
                                            frames=frames, **kw))
    return _runs[key]


@pytest.mark.parametrize("angle", [60.0, 90.0, 120.0])
def test_sessile_drop_rests_as_spherical_cap(angle):
    r = sessile(angle)
    e = r.report.data["error"]
    start = r.report.data["inputs"]["scene"]["initial_angle"]
    assert abs(start - angle) >= 20                        # the contact line had to move
    assert abs(e["contact_angle_sphere_fit_deg"] - angle) < 3.0
    assert abs(e["contact_angle_measured_deg"] - angle) < 3.0
    assert e["contact_angle_measured_spread_deg"] < 3.0
    ref = spherical_cap(r.report.data["inputs"]["scene"]["volume_mm3"], angle)
    assert abs(e["height_mm"] / ref["h"] - 1) < 0.03
    assert abs(e["base_radius_mm"] / ref["a"] - 1) < 0.03
    assert e["volume_relative_drift_max"] < 1e-3
    assert e["inverted_triangles"] == 0
    # at rest: the last 50 frames moved the contact line by less than 0.2 % of its radius
    base = np.array(r.history["base_radius"])
    assert np.ptp(base[-50:]) < 2e-3 * base[-1]
    assert r.report.data["operators"]["used"]["contact_angle"].startswith("eq 2.8")
    assert "ε = 0" in r.report.data["operators"]["left_out"]["friction"]   # μ = 0: friction left out, said why


def test_contact_angle_error_shrinks_under_refinement():
    errs = [abs(sessile(60.0, edge=h).report.data["error"]["contact_angle_sphere_fit_deg"] - 60.0)
            for h in (0.15, 0.1, 0.07)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1.5


def test_volume_drift_over_1000_steps_with_global_correction_and_mesh_health():
    r = sessile(60.0, edge=0.15, frames=1000)
    e = r.report.data["error"]
    assert r.report.data["performance"]["steps"] == 1000
    assert e["volume_relative_drift_max"] < 1e-3
    assert e["inverted_triangles"] == 0                    # checked after every step
    assert np.isfinite(r.V).all()
    vol = np.array(r.history["volume"])
    assert np.max(np.abs(vol / vol[0] - 1)) < 1e-3


def test_without_volume_correction_the_flow_loses_volume():
    # the reference the correction is measured against: the same flow, uncorrected, shrinks
    r = droplets(DropletInputs(scene="shrinking-sphere", edge_length=0.15, frames=50))
    assert r.report.data["error"]["volume_relative_change"] < -0.2


def test_hysteresis_band_holds_the_contact_line():
    # θr = 60° < 90° < θa = 120°: eq 2.8 gives no force, the drop keeps its start shape
    r = sessile(90.0, edge=0.15, frames=150, receding_angle=60.0, advancing_angle=120.0, initial_angle=90.0)
    e = r.report.data["error"]
    base = np.array(r.history["base_radius"])
    assert abs(base[-1] / base[0] - 1) < 0.01
    assert abs(e["contact_angle_sphere_fit_deg"] - 90.0) < 3.0
    # and outside the band the same drop moves: a 40°-wide band around 60° spreads it
    r2 = sessile(90.0, edge=0.15, frames=150, receding_angle=40.0, advancing_angle=60.0, initial_angle=90.0)
    assert r2.history["base_radius"][-1] > 1.1 * r2.history["base_radius"][0]


def test_cap_mesh_is_closed_and_exact():
    import trimesh

    V, F, cap = cap_mesh(2.0, 75.0, 0.1)
    tm = trimesh.Trimesh(V, F, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert abs(tm.volume / 2.0 - 1) < 0.01
    assert np.degrees(tm.face_angles.min()) > 20
    c, R = fit_sphere(V[V[:, 2] > 1e-9])
    assert R == pytest.approx(cap["R"], rel=1e-6)


def test_cli_writes_report_and_frames(tmp_path):
    from fabsim.cli import main

    out = tmp_path / "drops"
    rc = main(["droplets", "sessile", "--frames", "5", "--edge-length", "0.2", "--contact-angle", "120",
               "--save-frames", "--out", str(out), "--quiet", "--threads", "1"])
    assert rc == 0
    rep = json.loads((out / "report.json").read_text())
    for k in ("pipeline", "version", "inputs", "timings_s", "mesh", "operators", "error", "warnings", "ok"):
        assert k in rep
    assert rep["ok"] and rep["pipeline"] == "droplets"
    assert rep["inputs"]["inputs"]["contact_angle"] == 120.0 and rep["inputs"]["inputs"]["dt"] == 1e-3
    assert "op_mean_curvature_flow" in rep["timings_s"] and "total" in rep["timings_s"]
    assert sorted(p.name for p in (out / "frames").iterdir()) == [f"{k:05d}.ply" for k in range(5)]
    assert main(["droplets", "sessile", "--dt", "-1", "--out", str(tmp_path / "bad"), "--quiet"]) == 2
    assert not (tmp_path / "bad").exists()


def test_local_correction_removes_the_one_ring_mean_normal_rate():
    # eq 2.9-2.11 on a sphere moving outwards at a uniform normal speed: the one-ring mean
    # of a_i = u_i·n_i is a_i itself, so the local correction takes all of it away (the
    # rigid velocity is zero); the global correction alone (d = ΔV/A against the rest
    # volume) leaves the velocity as it is when the volume is already right
    from fabsim.sim.droplets.shapes import sphere_mesh

    V, F = sphere_mesh(1.0, 0.1)
    for local, kept in ((True, 0.0), (False, 1.0)):
        m = _core.DropMesh(V, F)
        n = m.vertex_normals()
        m.velocity = 3.0 * n
        _core.drop_volume_correction(m, 1e-3, local, not local)
        normal_speed = np.einsum("ij,ij->i", m.velocity, n)
        assert np.allclose(normal_speed, 3.0 * kept, atol=1e-9)

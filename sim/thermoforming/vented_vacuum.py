"""The vacuum phase with air pockets and vents (thesis §4.4), around SheetFormer.

Three ways to run, from the inputs:

- default: a first vacuum pass tracks the pockets under the thesis' assumption
  (every free point sees the full pressure difference), prunes the forest and
  drills a vent at each surviving leaf; when there are vents, a second vacuum
  pass from the end of the loading phase runs with them open and with the air
  of every other pocket trapped (isothermal). The formed sheet is the second
  pass's. No vents needed: the second pass is left out (it would repeat the first).
  A pocket still holding air gets a vent and another pass (at most three), unless
  its vent cannot be drilled or one is open under it already; each pocket left
  is reported (`second_pass.pockets_left`: where, how much air, why) and warned of.
- `--vents FILE`: one pass with those vents open, trapped air elsewhere.
- `--no-vents`: one pass with trapped air everywhere (what an unvented mold gives).

`form_with_air(...)` returns the final FormingRun and the report sections
`air_pockets` and `vents`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fabsim.sim.thermoforming.air_pockets import AirPocketForest, mold_depressions
from fabsim.sim.thermoforming.sheet_forming import FormingRun, SheetFormer
from fabsim.sim.thermoforming.vents import Vent, VentSizes, format_mm, read_vents_json, vents_from_pockets


@dataclass
class AirOutcome:
    run: FormingRun
    vents: list[Vent]
    sections: dict            # air_pockets, vents (report)
    warnings: list[str]
    operators: list[tuple[str, bool, str]]
    passes: list[FormingRun]
    # per sheet triangle (m,) int32, -1 where none: `pocket` the first pass's forest node
    # (not pruned; the latest holding the triangle at its start), `trapped` the final
    # pass's pocket still holding air over it at the end; {} when tracking is left out
    face_labels: dict = field(default_factory=dict)


def _forest(former: SheetFormer, vents: list[Vent] | None, trapped: bool) -> AirPocketForest:
    sdf = former.sdf

    def over_bed(p: np.ndarray) -> np.ndarray:
        d_mold, _ = sdf.eval_mold(p)
        return (p[:, 2] - sdf.bed_z) < d_mold if sdf.bed_z is not None else np.zeros(len(p), bool)

    def gap(p: np.ndarray) -> np.ndarray:
        return sdf.exact(p) - former.delta

    pos = None if not vents else np.array([v.position_mm for v in vents if v.drillable]).reshape(-1, 3)
    return AirPocketForest(former.faces, former.boundary, over_bed, gap, vents=pos, trapped_air=trapped,
                           vent_reach_mm=former.edge_mm + former.delta)


def _finish(forest: AirPocketForest, former: SheetFormer, run: FormingRun, threshold: float,
            labels: dict | None = None) -> dict:
    st = run.state
    trapped_vol = forest.trapped_air_volumes(st.x, st.attached)
    live = forest.face_node.copy()  # each triangle's pocket now (finish() clears it)
    forest.finish(former.step_index, st.x, st.attached, st.attach_step)
    forest.prune(threshold)
    if labels is not None:  # AirOutcome.face_labels: the first pass's pockets, the last pass's trapped air
        if "pocket" not in labels:
            pocket = np.full(forest.m, -1, np.int32)
            for n in forest.nodes:
                if not n.pruned:
                    pocket[n.faces] = n.id
            labels["pocket"] = pocket
        air = [nid for nid, v in trapped_vol.items() if v > 0]
        labels["trapped"] = np.where(np.isin(live, air), live, -1).astype(np.int32)
    d = forest.as_dict()
    d["trapped_at_end"] = [{"pocket": nid, "air_volume_mm3": float(v)} for nid, v in trapped_vol.items()]
    d["trapped_volume_at_end_mm3"] = float(sum(trapped_vol.values()))
    d["trapped_pockets_above_threshold"] = int(sum(v >= threshold for v in trapped_vol.values()))
    d["tracking_time_s"] = forest.time_s
    return d


MAX_VENTED_PASSES = 3


class _ProgressRange:
    """Maps the former's 0..1 progress of one pass into [lo, hi] of the run's, so
    the bar moves forward through several passes."""

    def __init__(self, former: SheetFormer, lo: float, hi: float, label: str = ""):
        self.former, self.lo, self.hi, self.label = former, lo, hi, label

    def __enter__(self):
        self.orig = self.former.progress
        self.former.progress = lambda f, m: self.orig(self.lo + (self.hi - self.lo) * f, self.label + m)
        return self

    def __exit__(self, *exc):
        self.former.progress = self.orig


def vents_worth_a_pass(proposed: list[Vent], vents: list[Vent], reach_mm: float) -> tuple[list[Vent], list[str]]:
    """The proposed vents worth another pass: drillable and not within reach_mm of
    a vent already there (a second vent there would change nothing). Returns them
    and, per proposed vent, why it is left out ("" when kept)."""
    have = np.array([v.position_mm for v in vents if v.drillable]).reshape(-1, 3)
    extra, why = [], []
    for v in proposed:
        d = np.linalg.norm(have - v.position_mm, axis=1) if len(have) else np.zeros(0)
        if not v.drillable:
            why.append(f"no vent can be drilled under it: {v.note}")
        elif len(d) and d.min() <= reach_mm:
            near = have[int(np.argmin(d))]
            why.append(f"the vent at {format_mm(near)} mm is under it already: the sheet closes over that vent "
                       "before this air reaches it")
        else:
            extra.append(v)
            why.append("")
    return extra, why


def pockets_left(still, info: dict, proposed: list[Vent], why: list[str], thr: float, last: bool) -> list[dict]:
    """The pockets the last pass left with air above the threshold: where (the
    sheet's point over the thickest air, mm), how much, and why no vent clears it."""
    vol = {t["pocket"]: t["air_volume_mm3"] for t in info["trapped_at_end"]}
    out = []
    for node, v, w in zip(still, proposed, why):
        if not w:
            w = (f"a vent at {format_mm(v.position_mm)} mm would be next; not checked: {MAX_VENTED_PASSES} vented passes "
                 "done" if last else "")
        out.append({"pocket": node.id, "position_mm": [float(c) for c in node.last_position],
                    "air_volume_mm3": float(vol[node.id]), "why": w, "vent_tried": v.as_dict()})
    return [p for p in out if p["air_volume_mm3"] >= thr]


def _vented_passes(former, inputs, mold, bvh, run1, z_end, vents, sizes, thr, pressure_pa, on_step, sections,
                   warnings, ops, passes, labels=None):
    """Vacuum passes from the end of loading with the vents open and trapped air
    elsewhere; where a pocket still traps air above the threshold, a vent is
    added at it and the pass repeated (at most MAX_VENTED_PASSES)."""
    history = []
    left: list[dict] = []
    reach = former.edge_mm + former.delta
    for k in range(MAX_VENTED_PASSES):
        forest = _forest(former, vents, True)
        # pass k fills [1 - 2^-(k+1), 1 - 2^-(k+2)] of the run's bar: 0.5-0.75, then 0.75-0.875, ...
        with _ProgressRange(former, 1 - 0.5 ** (k + 1), 1 - 0.5 ** (k + 2), f"vented pass {k + 1}: "):
            run = former.form(z_end, z_end, inputs.load_step_mm, pressure_pa, inputs.pressure_steps,
                              inputs.hold_steps, initial=run1.loaded_state, on_step=on_step, air=forest)
        run.timings.pop("loading_phase", None)  # it starts from the loaded state
        t_vac = run.timings.pop("vacuum_phase")
        info = _finish(forest, former, run, thr, labels)
        history.append({"vents": len(vents), "trapped_volume_at_end_mm3": info["trapped_volume_at_end_mm3"],
                        "trapped_pockets_above_threshold": info["trapped_pockets_above_threshold"],
                        "time_s": t_vac})
        passes.append(run)
        still = [forest.nodes[t["pocket"]] for t in info["trapped_at_end"] if t["air_volume_mm3"] >= thr]
        if not still:
            left = []
            break
        proposed = vents_from_pockets(mold, bvh, still, sizes,
                                      [t["air_volume_mm3"] for t in info["trapped_at_end"] if t["air_volume_mm3"] >= thr])
        extra, why = vents_worth_a_pass(proposed, vents, reach)
        left = pockets_left(still, info, proposed, why, thr, k == MAX_VENTED_PASSES - 1)
        if not extra or k == MAX_VENTED_PASSES - 1:
            break
        for v in extra:
            v.source += f" (added after vented pass {k + 1})"
        vents = vents + extra
    # the formed sheet is the last pass's; its log and counters cover every pass
    run.timings = {**run1.timings, "vacuum_phase_vented": sum(h["time_s"] for h in history)}
    run.steps = run1.steps + [s for i, r in enumerate(passes[1:])
                              for s in (s.__class__(**{**s.__dict__, "phase": f"vented{i + 1} " + s.phase})
                                        for s in r.steps)]
    for r in passes[:-1]:
        run.yielded_ever = run.yielded_ever | r.yielded_ever
        run.max_fold_faces = max(run.max_fold_faces, r.max_fold_faces)
        run.max_plastic_residual = max(run.max_plastic_residual, r.max_plastic_residual)
        run.direct_solver_retries += r.direct_solver_retries
        run.direct_solver_rescues += r.direct_solver_rescues
        run.residual_judged_trials += r.residual_judged_trials
    # every pass counts: the vents of the last pass were placed from the earlier passes' sheets
    run.unconverged = [{**u, "phase": (f"vented{i} " if i else "") + u["phase"]}
                       for i, r in enumerate(passes) for u in r.unconverged]
    info["passes"] = history
    info["pockets_left"] = left
    sections["air_pockets"]["second_pass"] = info
    ops.append(("second_vacuum_pass", True, f"{len(history)} vented pass(es), finally {len(vents)} vent(s) open, the "
                "air of any other pocket trapped (isothermal)"))
    if info["trapped_pockets_above_threshold"]:
        warnings.append(f"with the vents open, {info['trapped_pockets_above_threshold']} pocket(s) still trap "
                        f"{info['trapped_volume_at_end_mm3']:.1f} mm³ of air (threshold {thr:g} mm³) after "
                        f"{len(history)} vented pass(es): move or add vents (--vents)")
    for p in left:
        warnings.append(f"air pocket {p['pocket']} at {format_mm(p['position_mm'])} mm keeps {p['air_volume_mm3']:.1f} mm³: "
                        f"{p['why']}")
    return run, vents


def form_with_air(former: SheetFormer, inputs, mold, bvh, z_start: float, z_end: float, pressure_pa: float,
                  on_step=None) -> AirOutcome:
    sizes = VentSizes(inputs.vent_surface_diameter_mm, inputs.vent_surface_depth_mm, inputs.vent_channel_diameter_mm)
    thr = float(inputs.pocket_threshold_mm3)
    warnings: list[str] = []
    ops: list[tuple[str, bool, str]] = []
    user = read_vents_json(inputs.vents_path, mold, bvh, sizes) if inputs.vents_path else None
    dep = mold_depressions(mold.vertices, mold.faces, inputs.work_area_mm)
    trap = [v for v in dep["volumes_mm3"] if v >= thr]
    if not trap and user is None and not inputs.all_operators:
        # nothing can seal air above the threshold: the thesis' turtle case
        why = (f"the mold's top surface has no depression holding {thr:g} mm³ or more "
               f"({dep['count']} depression(s), largest {max(dep['volumes_mm3'], default=0.0):.2g} mm³, deepest "
               f"{dep['max_depth_mm']:.2g} mm): the sheet cannot trap air on a perforated bed")
        run = former.form(z_start, z_end, inputs.load_step_mm, pressure_pa, inputs.pressure_steps,
                          inputs.hold_steps, on_step=on_step)
        ops += [("air_pocket_tracking", False, why), ("trapped_air", False, why), ("second_vacuum_pass", False, why)]
        sections = {"air_pockets": {"mode": "not_needed", "threshold_mm3": thr, "depressions": dep},
                    "vents": {"count": 0, "sizes": sizes.__dict__, "vents": []}}
        return AirOutcome(run, [], sections, warnings, ops, [run])
    mode = "vents_file" if user is not None else ("no_vents" if inputs.no_vents else "detect_then_vent")
    first_trapped = mode != "detect_then_vent"
    forest1 = _forest(former, user, first_trapped)
    # with depressions to vent, the vented passes will take the second half of the bar
    with _ProgressRange(former, 0.0, 0.5 if mode == "detect_then_vent" and trap else 1.0):
        run1 = former.form(z_start, z_end, inputs.load_step_mm, pressure_pa, inputs.pressure_steps,
                           inputs.hold_steps, on_step=on_step, air=forest1)
    labels: dict = {}
    pass1 = _finish(forest1, former, run1, thr, labels)
    pass1["trapped_air"] = first_trapped
    sections = {"air_pockets": {"mode": mode, "threshold_mm3": thr, "depressions": dep, "first_pass": pass1}}
    ops.append(("air_pocket_tracking", True, "§4.4.1-4.4.2: weak dual graph each vacuum step, forest, pruning "
                f"below {thr:g} mm³; " + (f"{len(trap)} depression(s) of the mold can hold {thr:g} mm³ or more"
                                           if trap else "forced (--vents or --all-operators)")))
    passes = [run1]
    final = run1
    if mode == "detect_then_vent":
        vents = vents_from_pockets(mold, bvh, forest1.surviving_leaves(), sizes)
        ops.append(("trapped_air", False, "first pass: the thesis' assumption, every free point sees the full "
                    "pressure difference"))
        if vents and any(v.drillable for v in vents):
            final, vents = _vented_passes(former, inputs, mold, bvh, run1, z_end, vents, sizes, thr, pressure_pa,
                                          on_step, sections, warnings, ops, passes, labels)
        else:
            ops.append(("second_vacuum_pass", False, "no pocket above the threshold: no vent needed, a second "
                        "pass would repeat the first"))
    else:
        vents = user or []
        ops.append(("trapped_air", True, "--no-vents: every sealed pocket keeps its air" if mode == "no_vents"
                    else "the vents file's vents are open; any other sealed pocket keeps its air"))
        ops.append(("second_vacuum_pass", False, "vents are given (or none wanted): one pass"))
        if pass1["trapped_pockets_above_threshold"]:
            warnings.append(f"{pass1['trapped_pockets_above_threshold']} pocket(s) trap "
                            f"{pass1['trapped_volume_at_end_mm3']:.1f} mm³ of air under the sheet at the end "
                            f"(threshold {thr:g} mm³): the sheet does not reach the mold there")
        if mode == "no_vents":
            needed = vents_from_pockets(mold, bvh, forest1.surviving_leaves(), sizes)
            sections["air_pockets"]["vents_that_would_help"] = [v.as_dict() for v in needed]
    for v in vents:
        if v.worth_a_warning:
            warnings.append(f"vent ({v.source}): {v.note}")
    sections["vents"] = {"count": len(vents), "sizes": sizes.__dict__, "vents": [v.as_dict() for v in vents]}
    return AirOutcome(final, vents, sections, warnings, ops, passes, labels)

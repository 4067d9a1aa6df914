"""Computational thermoforming (thesis ch. 4): a textured mold, a heated sheet lowered
onto it and sucked on by vacuum, air pockets and vents, the pre-distorted print.

    pipeline.py      thermoform(inputs) / run_thermoform(inputs, out_dir): the one pipeline
    thermoform_report.py  its report: operators, solver and sheet figures, warnings
    inputs.py        ThermoformInputs: every option with the thesis' default
    sheet_mesh.py    the clamped sheet's rest mesh (Triangle)
    mold_sdf.py      the solid the sheet meets (mold SDF + bed)
    sheet_forming.py the quasi-static loading and vacuum phases (Newton per step in the core)
    air_pockets.py   sealed air pockets and their forest (§4.4)
    vented_vacuum.py the vacuum phase with vents open and trapped air (§4.4)
    vents.py         vent positions and the vented, printable mold (Fig 4.11)
    pattern.py       the pre-distorted print (§4.3.3)
    hencky.py        Hencky's free-inflation reference
    fit_material.py  σ0, K (and Y) fitted to a measurement (§4.6)
"""

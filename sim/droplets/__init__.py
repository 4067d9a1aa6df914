"""Real-time water drops on deformable surface meshes (thesis ch. 2).

    simulation.py  DropletInputs, DropSim, droplets(inputs) / run_droplets(inputs, out_dir)
    shapes.py      sphere and spherical-cap drop meshes, cap geometry, sphere fit
    scenes.py      the thesis' scenes (§2.5): initial meshes, solids, measurements
    merge.py       merging touching drops (§2.4.3)
    wiper.py       the rain-on-glass wiper (Fig 2.17)
    view.py        the scenes played live in a VTK window (`fabsim droplets --view`)
"""

"""Computational hydrographic printing (thesis ch. 3): the floating film's flow as the
object is dipped, the map from film pixels to the surface, the film pattern to print;
multi-immersion (§3.5) and the automatic choice of dipping directions.

    pipeline.py        hydrograph(inputs) / run_hydrograph(inputs, out_dir): one dip
    hydrograph_report.py  its report: operators, result sections, warnings
    immersion.py       one simulated immersion (Algorithm 1) and its pixel map, per film model
    placement.py       the model's pose over the film, calibration files, checks (§3.3, §3.4)
    film_colours.py    the printer pixel grid, the pattern's colours, the ink thickness (§3.3.4)
    film.py            the film's 2D domain and its Stokes velocity (§3.3.2)
    viscous_sheet.py   the nonlinear viscous sheet film model (§3.3.3-§3.3.5)
    section.py         the object's cross-section with the water plane, the contact line
    pixel_map.py       the pixel map φ: film pixel -> point on the object (§3.3.6)
    examples.py        the thesis' accuracy set-ups (§3.6.1.3)
    dip_stretch.py     the film's stretch on the model for one direction (§3.5.1)
    region_labelling.py  the segmentation as a labelling of the triangles: stretch against seams,
                       alpha-expansion (§3.5.1, issue 21)
    region_islands.py  its regions and islands, the minimum region area, the region figures
    seam_weights.py    seam weights across regions (§3.5.3, eq 3.7)
    multi_immersion.py several dips, each printing what it stretches least (§3.5)
    multi_immersion_report.py  its report: operators, per-direction account, warnings
    atlas.py           four views of a coloured model in one image (segmentation, unreachable)
    auto_directions.py the automatic choice of dipping directions and their order
"""

"""The `fabsim` command line (headless): main.py builds the parser from each command's
module (thermoform, hydrograph, droplets, fit_material, device, and the GUI's entry);
common.py holds what every command shares (one-line errors, progress, --out/--threads)."""

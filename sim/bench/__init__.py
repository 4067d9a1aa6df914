"""`fabsim bench`: error against run time for every pipeline (benchmarks/).

    runner.py    run_bench: runs the pipelines' sweeps, writes bench.json / bench.md / plots
    tables.py    shared formatting, tables and plots
    thermoforming.py, hydrographics.py, multi_immersion.py, droplets.py: each pipeline's sweeps
"""

"""Machines and calibration (thesis §3.4, §4.5; devices/PROTOCOL.md).

grbl            GRBL 1.1 linear-stage driver (the dipping motor, the former's clamp)
grbl_emulator   a GRBL 1.1 emulator behind a pseudo-terminal
bath            bath / vacuum-former controller driver (line protocol)
bath_emulator   its emulator (thermal model, watchdog, faults)
jobs            the dip and thermoforming jobs, with JSON-lines logs and safe stops
calibration     object pose in the film frame from a depth scan (markers + robust ICP)
scan_synth      synthetic depth scans for tests
charuco         pose from camera images of ChArUco boards
common          the shared simulated clock and DeviceError
"""

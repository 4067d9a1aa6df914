"""The desktop application's models, without Qt (testable without a screen): the project
document, the device session, the calibration job, the step scrubber."""

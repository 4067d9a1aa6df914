"""The Qt desktop application (PySide6, VTK in Qt): the only place Qt is imported.
window.py is the main window; panels.py the docks; viewport.py the 3D view; worker.py runs
pipelines off the UI thread; main.py is `fabsim gui`."""

"""Undoable edits (QUndoStack): each command calls the plain Project's methods."""
from __future__ import annotations

import numpy as np
from PySide6.QtGui import QUndoCommand


class AddVent(QUndoCommand):
    def __init__(self, project, position, index: int | None = None):
        super().__init__("add vent")
        self.p, self.pos = project, np.asarray(position, float)
        self.index = len(project.vents) if index is None else index

    def redo(self):
        self.p.insert_vent(self.index, self.pos)

    def undo(self):
        self.p.remove_vent(self.index)


class MoveVent(QUndoCommand):
    def __init__(self, project, index: int, old, new):
        super().__init__("move vent")
        self.p, self.index, self.old, self.new = project, index, np.asarray(old, float), np.asarray(new, float)

    def redo(self):
        self.p.move_vent(self.index, self.new)

    def undo(self):
        self.p.move_vent(self.index, self.old)


class DeleteVent(QUndoCommand):
    def __init__(self, project, index: int):
        super().__init__("delete vent")
        self.p, self.index = project, index
        self.pos = np.asarray(project.vents[index], float)

    def redo(self):
        self.p.remove_vent(self.index)

    def undo(self):
        self.p.insert_vent(self.index, self.pos)


class AddDirection(QUndoCommand):
    def __init__(self, project, d, index: int | None = None):
        super().__init__("add direction")
        self.p, self.d = project, np.asarray(d, float)
        self.index = len(project.directions) if index is None else index

    def redo(self):
        self.p.insert_direction(self.index, self.d)

    def undo(self):
        self.p.remove_direction(self.index)


class SetDirection(QUndoCommand):
    def __init__(self, project, index: int, new, old=None):
        super().__init__("change direction")
        self.p, self.index = project, index
        self.old = np.asarray(project.directions[index] if old is None else old, float)
        self.new = np.asarray(new, float)

    def redo(self):
        self.p.set_direction(self.index, self.new)

    def undo(self):
        self.p.set_direction(self.index, self.old)


class DeleteDirection(QUndoCommand):
    def __init__(self, project, index: int):
        super().__init__("delete direction")
        self.p, self.index = project, index
        self.d = np.asarray(project.directions[index], float)

    def redo(self):
        self.p.remove_direction(self.index)

    def undo(self):
        self.p.insert_direction(self.index, self.d)


class SetSetting(QUndoCommand):
    def __init__(self, project, name: str, value):
        super().__init__(f"set {name}")
        self.p, self.name, self.new, self.old = project, name, value, project.setting(name)

    def redo(self):
        self.p.set_setting(self.name, self.new)

    def undo(self):
        self.p.set_setting(self.name, self.old)


class SetPlacement(QUndoCommand):
    """Placement (units/scale/rotation/offset) reloads the model; a placement
    the loader rejects raises in redo() before the stack records it."""

    def __init__(self, project, old, new, applied: bool = True):
        super().__init__("placement")
        self.p, self.old, self.new, self._skip = project, old, new, applied

    def redo(self):
        if self._skip:  # the window applied it already (and reported a rejected placement)
            self._skip = False
            return
        self.p.set_placement(self.new)

    def undo(self):
        self.p.set_placement(self.old)

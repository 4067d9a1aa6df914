"""Undoable edits (QUndoStack): each command calls the plain Project's methods."""
from __future__ import annotations

import numpy as np
from PySide6.QtGui import QUndoCommand

from fabsim.app.workbench.project import Project


class PointEdit(QUndoCommand):
    """Add, move or delete one point of one of the project's point lists: the vents
    (positions, placed mold frame, mm) or the dipping directions (unit vectors, model
    frame). kind: 'vent' | 'direction'; old / new: the point at `index` before / after
    the edit, None where there is none (an add has no old, a delete no new)."""

    # kind -> the Project's (insert, replace, remove) methods and the word for a replace
    EDITS = {"vent": (Project.insert_vent, Project.move_vent, Project.remove_vent, "move"),
             "direction": (Project.insert_direction, Project.set_direction, Project.remove_direction, "change")}

    def __init__(self, project, kind: str, index: int, old, new):
        self.insert, self.replace, self.remove, replace_word = self.EDITS[kind]
        verb = "add" if old is None else "delete" if new is None else replace_word
        super().__init__(f"{verb} {kind}")
        self.p, self.index = project, index
        self.old = None if old is None else np.asarray(old, float)
        self.new = None if new is None else np.asarray(new, float)

    def _apply(self, before, after) -> None:
        if before is None:
            self.insert(self.p, self.index, after)
        elif after is None:
            self.remove(self.p, self.index)
        else:
            self.replace(self.p, self.index, after)

    def redo(self):
        self._apply(self.old, self.new)

    def undo(self):
        self._apply(self.new, self.old)


def add_vent(project, position, index: int | None = None) -> PointEdit:
    return PointEdit(project, "vent", len(project.vents) if index is None else index, None, position)


def move_vent(project, index: int, old, new) -> PointEdit:
    return PointEdit(project, "vent", index, old, new)


def delete_vent(project, index: int) -> PointEdit:
    return PointEdit(project, "vent", index, project.vents[index], None)


def add_direction(project, d, index: int | None = None) -> PointEdit:
    return PointEdit(project, "direction", len(project.directions) if index is None else index, None, d)


def set_direction(project, index: int, new, old=None) -> PointEdit:
    """old: the direction before (a drag already moved it), else the project's."""
    return PointEdit(project, "direction", index, project.directions[index] if old is None else old, new)


def delete_direction(project, index: int) -> PointEdit:
    return PointEdit(project, "direction", index, project.directions[index], None)


class SetSetting(QUndoCommand):
    def __init__(self, project, name: str, value):
        super().__init__(f"set {name}")
        self.p, self.name, self.new, self.old = project, name, value, project.setting(name)

    def redo(self):
        self.p.set_setting(self.name, self.new)

    def undo(self):
        self.p.set_setting(self.name, self.old)


class SetPlacement(QUndoCommand):
    """Placement (units/scale/rotation/offset) and texture: both reload the model;
    old / new: (Placement, texture path or None). A placement the loader rejects
    raises in redo() before the stack records it."""

    def __init__(self, project, old, new, applied: bool = True):
        super().__init__("placement")
        self.p, self.old, self.new, self._skip = project, old, new, applied

    def redo(self):
        if self._skip:  # the window applied it already (and reported a rejected placement)
            self._skip = False
            return
        self._apply(*self.new)

    def undo(self):
        self._apply(*self.old)

    def _apply(self, placement, texture) -> None:
        self.p.load_model(self.p.model_path, texture, placement)

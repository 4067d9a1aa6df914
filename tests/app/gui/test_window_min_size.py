"""The main window fits a 1280x800 screen (offscreen): the docks' panels used to
add up to a minimum height of 906-926 px, so `fabsim gui --size 1400x900` came up
taller than asked and the window could not be made smaller. Tall panels scroll
(vertically) instead; nothing is squeezed below its own minimum."""
from __future__ import annotations

import pytest

pytest.importorskip("PySide6", reason="PySide6 is not installed (pip install -e '.[gui]')")
pytest.importorskip("pytestqt", reason="pytest-qt is not installed (pip install -e '.[test]')")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _not_clipped(window):
    """Every dock's panel (or, in a scroll area, the panel inside it) at least its
    minimum size, and no scroll area scrolling sideways."""
    from PySide6.QtWidgets import QScrollArea

    for key, dock in window.docks.items():
        w = dock.widget()
        if isinstance(w, QScrollArea):
            inner = w.widget()
            assert inner.height() >= inner.minimumSizeHint().height(), key
            assert not w.horizontalScrollBar().isVisible() or not dock.isVisible(), key
        elif dock.isVisible() and not dock.visibleRegion().isEmpty():
            assert w.height() >= w.minimumSizeHint().height(), key


@pytest.mark.parametrize("workflow", ["thermoforming", "hydrographics", "drops"])
def test_the_window_fits_1280x800(qtbot, window, workflow):
    window.project.set_workflow(workflow)
    window.resize(1280, 800)
    window.show()
    qtbot.waitExposed(window)
    qtbot.wait(200)
    hint = window.minimumSizeHint()
    assert hint.height() <= 800 and hint.width() <= 1280, hint
    assert (window.width(), window.height()) == (1280, 800)
    _not_clipped(window)


def test_the_asked_size_is_kept(qtbot, window):
    """`fabsim gui --size 1400x900` gives 1400x900 (it gave 906 px high)."""
    window.resize(1400, 900)
    window.show()
    qtbot.waitExposed(window)
    qtbot.wait(200)
    assert (window.width(), window.height()) == (1400, 900)
    _not_clipped(window)

"""Dark and light themes (Fusion style with a palette)."""
from __future__ import annotations

from PySide6.QtGui import QColor, QPalette


def apply(app, dark: bool) -> None:
    if app is None:
        return
    app.setStyle("Fusion")
    p = QPalette()
    if dark:
        base, window, text, button, hl = "#1e1f22", "#2b2d31", "#e6e6e6", "#3a3d42", "#e08a2c"
    else:
        base, window, text, button, hl = "#ffffff", "#eceff1", "#1b1b1b", "#e0e3e6", "#2c7be0"
    for role, c in ((QPalette.Window, window), (QPalette.Base, base), (QPalette.AlternateBase, window),
                    (QPalette.Button, button), (QPalette.Text, text), (QPalette.WindowText, text),
                    (QPalette.ButtonText, text), (QPalette.ToolTipBase, window), (QPalette.ToolTipText, text),
                    (QPalette.Highlight, hl), (QPalette.HighlightedText, "#ffffff")):
        p.setColor(role, QColor(c))
    p.setColor(QPalette.Disabled, QPalette.Text, QColor("#808080"))
    p.setColor(QPalette.Disabled, QPalette.ButtonText, QColor("#808080"))
    app.setPalette(p)


def style_plot(plot, dark: bool) -> None:
    """A pyqtgraph PlotWidget in the theme's colours (its own default is black whatever the theme)."""
    bg, fg = ("#1e1f22", "#c8c8c8") if dark else ("#ffffff", "#303030")
    plot.setBackground(bg)
    for name in ("left", "bottom"):
        ax = plot.getAxis(name)
        ax.setPen(fg)
        ax.setTextPen(fg)

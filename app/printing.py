"""The pattern at 100 % physical scale: PDF at exact size (QPdfWriter) and
printing through Qt's print support. The size comes from pattern.png's DPI
(fabsim writes the physical size into the file); the clamp rectangle drawn in
the image is the alignment frame."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QMarginsF, QRectF, QSizeF
from PySide6.QtGui import QImage, QPageLayout, QPageSize, QPainter, QPdfWriter


def image_size_mm(img: QImage) -> tuple[float, float]:
    dpm = img.dotsPerMeterX() or 11811  # 300 dpi when the file says nothing
    dpm_y = img.dotsPerMeterY() or dpm
    return img.width() / dpm * 1000.0, img.height() / dpm_y * 1000.0


def _load(path) -> QImage:
    img = QImage(str(path))
    if img.isNull():
        raise OSError(f"{path}: cannot read the pattern image")
    return img


def export_pdf(pattern_png, pdf_path) -> tuple[float, float]:
    """One page exactly the pattern's physical size, the image filling it.
    Returns the page size in mm."""
    img = _load(pattern_png)
    w_mm, h_mm = image_size_mm(img)
    writer = QPdfWriter(str(pdf_path))
    writer.setPageSize(QPageSize(QSizeF(w_mm, h_mm), QPageSize.Millimeter, "pattern", QPageSize.ExactMatch))
    writer.setPageMargins(QMarginsF(0, 0, 0, 0), QPageLayout.Millimeter)
    dpi = max(72, round(img.dotsPerMeterX() * 0.0254)) if img.dotsPerMeterX() else 300
    writer.setResolution(dpi)
    writer.setTitle(Path(pattern_png).name)
    writer.setCreator("fabsim")
    p = QPainter(writer)
    try:
        # device units are 1/dpi inch: the image's own pixels give its physical size
        p.drawImage(QRectF(0, 0, w_mm / 25.4 * dpi, h_mm / 25.4 * dpi), img)
    finally:
        p.end()
    return w_mm, h_mm


def paint_on_printer(printer, pattern_png) -> tuple[float, float]:
    """Paint the pattern at 100 % on a QPrinter (full page, top-left)."""
    img = _load(pattern_png)
    w_mm, h_mm = image_size_mm(img)
    printer.setFullPage(True)
    res = printer.resolution()
    p = QPainter(printer)
    try:
        p.drawImage(QRectF(0, 0, w_mm / 25.4 * res, h_mm / 25.4 * res), img)
    finally:
        p.end()
    return w_mm, h_mm


def print_dialog(parent, pattern_png) -> bool:
    from PySide6.QtPrintSupport import QPrintDialog, QPrinter

    printer = QPrinter(QPrinter.HighResolution)
    dlg = QPrintDialog(printer, parent)
    dlg.setWindowTitle("Print the pattern at 100 %")
    if dlg.exec() != QPrintDialog.Accepted:
        return False
    paint_on_printer(printer, pattern_png)
    return True

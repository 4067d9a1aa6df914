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


def page_too_small(printer, pattern_png) -> str | None:
    """A sentence when the printer's paper is smaller than the pattern (100 % would crop it), else None."""
    w_mm, h_mm = image_size_mm(_load(pattern_png))
    r = printer.pageLayout().fullRect(QPageLayout.Millimeter)
    pw, ph = r.width(), r.height()
    if w_mm > pw + 0.5 or h_mm > ph + 0.5:
        return (f"the pattern is {w_mm:.1f} × {h_mm:.1f} mm, the paper {pw:.1f} × {ph:.1f} mm: at 100 % it is "
                "cropped (choose a larger paper, or export the PDF and tile it)")
    return None


def preview_dialog(parent, pattern_png):
    """Qt's print preview of the pattern at 100 % (the page as it will print: full page,
    top-left, the alignment frame included); opened window-modal, returned."""
    from PySide6.QtPrintSupport import QPrinter, QPrintPreviewDialog

    printer = QPrinter(QPrinter.HighResolution)
    dlg = QPrintPreviewDialog(printer, parent)
    dlg.setWindowTitle("Print preview: the pattern at 100 %")
    dlg.paintRequested.connect(lambda pr: paint_on_printer(pr, pattern_png))
    dlg.printer_ = printer   # kept alive with the dialog
    dlg.open()
    return dlg


def print_dialog(parent, pattern_png) -> tuple[bool, str | None]:
    """Qt's print dialog, then the pattern at 100 %: (printed, a warning when the paper was too small)."""
    from PySide6.QtPrintSupport import QPrintDialog, QPrinter

    printer = QPrinter(QPrinter.HighResolution)
    dlg = QPrintDialog(printer, parent)
    dlg.setWindowTitle("Print the pattern at 100 %")
    if dlg.exec() != QPrintDialog.Accepted:
        return False, None
    small = page_too_small(printer, pattern_png)
    paint_on_printer(printer, pattern_png)
    return True, small

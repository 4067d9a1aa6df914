# PyInstaller recipe for a self-contained fabsim desktop bundle (one folder).
#   make bundle   (a regular install in build/bundle-venv, then this spec)
# gives dist/fabsim-gui/fabsim-gui; packaging/README.md has the desktop entry steps.
# Not built by the tests (it takes minutes and ~1.1 GB).
from PyInstaller.utils.hooks import collect_data_files, collect_dynamic_libs, collect_submodules

hidden = (collect_submodules("vtkmodules") + collect_submodules("fabsim") + ["pyqtgraph", "trimesh", "manifold3d",
          "triangle", "scipy.sparse.csgraph", "PIL.ImageCms", "networkx", "lxml.etree"])
datas = (collect_data_files("fabsim.resources") + collect_data_files("trimesh") + collect_data_files("pyqtgraph")
         + collect_data_files("colour"))
binaries = collect_dynamic_libs("fabsim") + collect_dynamic_libs("vtkmodules") + collect_dynamic_libs("manifold3d")

a = Analysis(["fabsim_gui_entry.py"], pathex=[], binaries=binaries, datas=datas, hiddenimports=hidden,
             excludes=["tkinter", "PySide6.QtWebEngineCore", "PySide6.QtQuick", "dask", "distributed"],
             noarchive=False)
pyz = PYZ(a.pure)
exe = EXE(pyz, a.scripts, [], exclude_binaries=True, name="fabsim-gui", console=False,
          icon="../../resources/icons/fabsim.svg")
coll = COLLECT(exe, a.binaries, a.datas, name="fabsim-gui")

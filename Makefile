# fabsim: `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
BUILD_REQS := scikit-build-core nanobind cmeel-eigen ninja
STAMP  := $(VENV)/.fabsim-installed
CORE_SOURCES := $(shell find core -name '*.cpp' -o -name '*.h') CMakeLists.txt pyproject.toml
# The editable install maps each Python file at install time: a file added, moved or
# removed needs a reinstall, an edit does not. The list is rewritten only when it changes.
PY_FILES := $(VENV)/.fabsim-py-files

.PHONY: all demo test build bench bundle clean venv FORCE

all: build

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

# The editable install compiles the C++ core (scikit-build-core, persistent
# build dir). Build requirements live in the venv so rebuilds need no isolation.
$(PY_FILES): FORCE $(VENV)/bin/python
	@find sim app devices resources packaging -name '*.py' | LC_ALL=C sort > $@.new
	@cmp -s $@.new $@ && rm $@.new || mv $@.new $@

$(STAMP): $(VENV)/bin/python $(CORE_SOURCES) $(PY_FILES)
	$(PIP) install -q $(BUILD_REQS)
	$(PIP) install -q --no-build-isolation -e ".[gui,test]"
	touch $(STAMP)

venv: $(STAMP)
build: $(STAMP)

demo: build
	$(VENV)/bin/fabsim demo --out out/demo

# The GUI tests (tests/app/gui) start a private Xvfb for the VTK viewport: install it when missing.
# Qt's xcb platform needs libxcb-cursor0 besides icccm4 and keysyms1 to start at all.
XVFB_PKGS := xvfb libxcb-icccm4 libxcb-keysyms1 libxcb-cursor0
test: build
	@{ command -v Xvfb && { ldconfig -p | grep -q libxcb-cursor.so.0; }; } >/dev/null 2>&1 || \
	  ! command -v apt-get >/dev/null 2>&1 || \
	  apt-get install -y -q $(XVFB_PKGS) >/dev/null 2>&1 || \
	  { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q $(XVFB_PKGS) >/dev/null 2>&1; } || \
	  echo "make test: could not install Xvfb; the GUI tests that need a display will skip"
	$(VENV)/bin/ruff check sim app devices packaging tests
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest -q tests

bench: build
	$(VENV)/bin/fabsim bench --out out/bench

# The desktop application as a self-contained folder (packaging/README.md): dist/fabsim-gui/.
# PyInstaller cannot follow the development venv's editable redirect, so the bundle is made
# from a regular install of the package in its own venv.
BUNDLE_VENV := build/bundle-venv
bundle:
	test -x $(BUNDLE_VENV)/bin/python || $(PYTHON) -m venv $(BUNDLE_VENV)
	$(BUNDLE_VENV)/bin/python -m pip install -q --upgrade pip pyinstaller
	$(BUNDLE_VENV)/bin/python -m pip install -q --config-settings=build-dir=build/bundle-wheel ".[gui]"
	$(BUNDLE_VENV)/bin/pyinstaller --noconfirm --log-level ERROR --distpath dist --workpath build/pyinstaller \
	  packaging/pyinstaller/fabsim-gui.spec
	@echo "bundle: dist/fabsim-gui/fabsim-gui (packaging/README.md: desktop entry)"

clean:
	rm -rf build out dist $(STAMP)

"""Entry point of the bundled desktop application (PyInstaller)."""
import sys

from fabsim.app.gui.main import main

if __name__ == "__main__":
    sys.exit(main())

"""Entry point of the `fabsim` command (the parser lives in fabsim.app.cli.main)."""
from fabsim.app.cli.main import main

__all__ = ["main"]

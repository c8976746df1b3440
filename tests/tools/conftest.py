"""The tool tests import the cosam_cli package from scripts/ (the `cosam` wrapper's path)."""

from pathlib import Path
import sys

SCRIPTS = Path(__file__).resolve().parents[2] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))

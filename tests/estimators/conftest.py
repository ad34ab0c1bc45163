"""The estimator tests' helpers live in observer_helpers.py, a plain module next to this
file, importable under any import mode."""

import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

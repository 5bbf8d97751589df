"""Shared test set-up: make ``tests/reference.py`` importable from every test folder."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
sys.path.insert(0, str(Path(__file__).resolve().parent))

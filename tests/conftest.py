"""Shared test set-up: make the test-only helpers importable, pin the plot backend."""

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI: tiny matrices, threads only cost
sys.path.insert(0, str(Path(__file__).parent))

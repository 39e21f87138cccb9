"""The fuzz tests use the bag tests' message helpers (tests/core/bag/bagmsgs.py)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bag"))

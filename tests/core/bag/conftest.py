from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bagmsgs import make_types  # noqa: E402


@pytest.fixture(scope="session")
def types():
    return make_types()

"""Fixtures of the data tests: the hand-written recording of _highd_hand.py in a temporary folder."""

from pathlib import Path

import pytest
from _highd_hand import write_hand_recording


@pytest.fixture
def hand_dir(tmp_path: Path) -> Path:
    return write_hand_recording(tmp_path / "highd")

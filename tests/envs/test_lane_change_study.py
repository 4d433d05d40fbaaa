"""l_min bound: the path lengths by hand and what each bound does to a lane change (docs/control.md;
the study is the docs script scripts/lane_change_study.py, not part of the library)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from hpamoec.envs.actions import HybridAction
from hpamoec.envs.config import resolve_config

STUDY = Path(__file__).resolve().parents[2] / "scripts" / "lane_change_study.py"


def _study():
    spec = importlib.util.spec_from_file_location("lane_change_study", STUDY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


study = _study()
lane_change_profile = study.lane_change_profile

GEOMETRIC = math.sqrt(4 * 2.5 * math.sqrt(5) * 4 - 16)  # sqrt(4 R0 w - w^2), R0 = (L/2)/sin(atan(tan(pi/4)/2))


@pytest.mark.parametrize("bound", ["max", "min"])
def test_path_length_bounds_by_hand(bound):
    mode = HybridAction(resolve_config({"action": {"path_length_bound": bound}}), 3)
    vx = np.array([0.0, 10.0, 18.0])
    braking = vx**2 / (2 * 5.0)
    pick = np.maximum if bound == "max" else np.minimum
    l_min, l_max = mode.path_length_bounds(vx)
    np.testing.assert_allclose(l_min, np.maximum(pick(GEOMETRIC, braking), 5.0))
    np.testing.assert_allclose(l_max, np.maximum(l_min, 4.0 * vx))


def test_default_bound_is_max_and_bad_bound_named():
    assert resolve_config(None)["action"]["path_length_bound"] == "max"
    with pytest.raises(ValueError, match="path_length_bound"):
        resolve_config({"action": {"path_length_bound": "mean"}})


def test_min_bound_asks_for_an_implausible_lane_change_at_18_m_s():
    fast_min = lane_change_profile(18.0, "min")
    fast_max = lane_change_profile(18.0, "max")
    assert fast_min["l"] == pytest.approx(GEOMETRIC) and fast_max["l"] == pytest.approx(18.0**2 / 10.0)
    # both reach the target lane and stay on the road; the min bound's 8.6 m path needs a lateral
    # acceleration far beyond tyre limits (~4 g), the max bound's stays under 1 g
    for r in (fast_min, fast_max):
        assert not r["offroad"] and r["settle_time"] < 3.0
    assert fast_min["peak_lat_acc"] > 20.0 and fast_max["peak_lat_acc"] < 9.81
    assert fast_min["peak_lat_acc"] > 4 * fast_max["peak_lat_acc"]


def test_docs_table_is_what_the_study_prints():
    text = (STUDY.parents[1] / "docs" / "control.md").read_text(encoding="utf-8")
    rows = study.table().splitlines()
    assert len(rows) == 10 and rows[0].startswith("| v [m/s] | bound |")
    assert "\n".join(rows) in text

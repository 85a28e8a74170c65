"""The heuristics: the paper's H = (G·θ + β)·d on planar ramps, its sign, and where its constants come from."""

from __future__ import annotations

import json

import numpy as np
import pytest
from planning_support import grid_map

from joulepath.errors import ModelFileError
from joulepath.planning import BetaHeuristic, PaperHeuristic, ZeroHeuristic, heuristic_constants, make_heuristic

TAN10 = np.tan(np.radians(10.0))


def test_paper_heuristic_uses_straight_line_inclination_in_degrees():
    hm = grid_map(12.0, fn=lambda x, y: TAN10 * x)  # 10° ramp rising towards +x
    h = PaperHeuristic(G_up=6.0, G_down=1.2, beta=2.0, heightmap=hm)
    goal = np.array([10.0, 6.0])
    poses = np.array([[2.0, 6.0, 0.0]])  # 8 m downhill of the goal: line climbs at 10°
    d3 = np.hypot(8.0 - 0.5, (8.0 - 0.5) * TAN10)  # to the goal disc, along the 3-D line
    assert h(poses, goal, 0.5)[0] == pytest.approx((6.0 * 10.0 + 2.0) * d3, rel=1e-9)


def test_paper_heuristic_is_negative_on_steep_descents_and_zero_in_the_goal_disc():
    hm = grid_map(12.0, fn=lambda x, y: TAN10 * x)
    h = PaperHeuristic(G_up=6.0, G_down=1.2, beta=2.0, heightmap=hm)
    goal = np.array([2.0, 6.0])
    down = h(np.array([[10.0, 6.0, 0.0]]), goal, 0.5)[0]
    assert down == pytest.approx((-1.2 * 10.0 + 2.0) * np.hypot(7.5, 7.5 * TAN10), rel=1e-9)
    assert down < 0
    assert h(np.array([[2.3, 6.2, 1.0]]), goal, 0.5)[0] == 0.0


def test_beta_and_zero_heuristics():
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    np.testing.assert_allclose(BetaHeuristic(2.0)(poses, np.zeros(2), 0.5), [0.0, 2.0 * 4.5])
    np.testing.assert_array_equal(ZeroHeuristic()(poses, np.zeros(2), 0.5), [0.0, 0.0])


def test_constants_from_ramp_json(tmp_path):
    path = tmp_path / "ramp.json"
    path.write_text(json.dumps({"coef": [1, 2], "heuristic": {"G_up": 5.5, "G_down": 1.1, "beta": 1.7}}))
    consts, origin = heuristic_constants(path)
    assert consts == {"G_up": 5.5, "G_down": 1.1, "beta": 1.7} and origin == str(path)
    h, _ = make_heuristic("paper", grid_map(4.0), path)
    assert (h.G_up, h.G_down, h.beta) == (5.5, 1.1, 1.7)


def test_missing_constant_is_a_model_file_error(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"heuristic": {"G_up": 5.5, "beta": 1.7}}))
    with pytest.raises(ModelFileError, match="G_down"):
        heuristic_constants(path)


def test_constants_from_a_ramp_model_object():
    from joulepath.models.ramp import Heuristic, RampModel

    model = RampModel()
    model.heuristic_ = Heuristic(G_up=5.0, G_down=1.0, beta=2.5)
    consts, origin = heuristic_constants(model)
    assert consts == {"G_up": 5.0, "G_down": 1.0, "beta": 2.5} and origin == "model ramp"

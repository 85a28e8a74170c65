import numpy as np

from joulepath.lattice import Lattice, StateGrid, arc_poses, wrap_angle


def test_nine_curvatures_evenly_spaced():
    k = Lattice().curvatures
    assert k.shape == (9,)
    np.testing.assert_allclose(k[[0, 4, 8]], [-1.14, 0.0, 1.14])
    np.testing.assert_allclose(np.diff(k), 2.28 / 8)


def test_straight_primitive_moves_along_heading():
    lat = Lattice()
    end = lat.end_poses(np.array([[1.0, 2.0, np.pi / 2]]), np.array([4]))
    np.testing.assert_allclose(end[0], [1.0, 2.0 + 1.375, np.pi / 2], atol=1e-12)


def test_arc_end_lies_on_circle_of_radius_one_over_k():
    k = 1.14
    end = arc_poses(np.zeros((1, 3)), np.array([k]), np.array([1.375]))[0, 0]
    centre = np.array([0.0, 1.0 / k])  # left turn from the origin heading +x
    assert abs(np.hypot(*(end[:2] - centre)) - 1.0 / k) < 1e-12
    assert abs(end[2] - k * 1.375) < 1e-12


def test_arc_length_of_sampled_points_matches():
    s = np.linspace(0, 1.375, 2001)
    p = arc_poses(np.array([[0.3, -0.2, 0.7]]), np.array([-0.855]), s)[0]
    length = np.sum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])))
    assert abs(length - 1.375) < 1e-6


def test_left_and_right_arcs_mirror():
    lat = Lattice()
    ends = lat.successors(np.zeros(3))
    np.testing.assert_allclose(ends[:, 0], ends[::-1, 0], atol=1e-12)
    np.testing.assert_allclose(ends[:, 1], -ends[::-1, 1], atol=1e-12)


def test_wrap_angle_range():
    a = wrap_angle(np.array([-3 * np.pi, -np.pi, 0.0, np.pi, 3.5 * np.pi]))
    assert np.all(a > -np.pi) and np.all(a <= np.pi)
    np.testing.assert_allclose(np.cos(a), np.cos([-3 * np.pi, -np.pi, 0.0, np.pi, 3.5 * np.pi]), atol=1e-12)


def test_state_grid_heading_wraps():
    g = StateGrid(cell=0.25, heading_bins=32)
    k = g.key(np.array([[0.0, 0.0, -1e-6], [0.0, 0.0, 2 * np.pi - 1e-6], [0.26, -0.13, np.pi]]))
    assert tuple(k[0]) == tuple(k[1]) == (0, 0, 0)
    assert tuple(k[2]) == (1, -1, 16)

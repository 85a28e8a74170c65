import numpy as np

from joulepath.terrain import GridIndex


def test_box_query_returns_superset_with_exact_filter():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-5, 5, size=(20000, 2))
    idx = GridIndex(xy, cell=0.3)
    lo = rng.uniform(-6, 4, size=(50, 2))
    hi = lo + rng.uniform(0.1, 2.0, size=(50, 2))
    pts, box = idx.query_boxes(lo, hi)
    assert np.all(np.diff(box) >= 0)
    inside = np.all((xy[pts] >= lo[box]) & (xy[pts] <= hi[box]), axis=1)
    for b in range(50):
        truth = np.flatnonzero(np.all((xy >= lo[b]) & (xy <= hi[b]), axis=1))
        got = np.sort(pts[(box == b) & inside])
        np.testing.assert_array_equal(got, truth)


def test_box_entirely_outside_returns_nothing():
    xy = np.array([[0.0, 0.0], [1.0, 1.0]])
    pts, box = GridIndex(xy, cell=0.5).query_boxes(np.array([[5.0, 5.0]]), np.array([[6.0, 6.0]]))
    assert pts.size == 0 and box.size == 0

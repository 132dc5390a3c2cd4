"""ViewSet.from_lightfield: a subset of views made directly is the same, bit for bit, as the subset of
the whole set (it only crops and resizes the views it keeps); the selection rows split the grid."""

import numpy as np
import pytest
import torch

from lift_nb.method.objective import selection_rows, split_selection
from lift_nb.testing import small_procedural_lightfield
from lift_nb.views import ViewSet, object_box


@pytest.fixture(scope="module")
def lf():
    return small_procedural_lightfield(size=(48, 36), views=(5, 5))


@pytest.mark.parametrize("max_side", [None, 20, 96])
def test_a_subset_made_directly_equals_the_subset_of_the_whole_set(lf, max_side):
    box = object_box([lf.masks])
    keep = np.array([3, 0, 12, 24, 7])  # any order, not sorted
    whole = ViewSet.from_lightfield(lf, box, max_side)
    direct = ViewSet.from_lightfield(lf, box, max_side, views=keep)
    ref = whole.subset(keep)
    for name in ("images", "masks", "cam_to_centre", "K"):
        assert torch.equal(getattr(direct, name), getattr(ref, name)), name
    assert np.array_equal(direct.index, keep)
    # the set owns its memory: writing into it leaves the light field as it was
    before = lf.images.copy()
    ViewSet.from_lightfield(lf).images.fill_(0.5)
    assert np.array_equal(lf.images, before)


@pytest.mark.parametrize("n_views, n", [(81, 8), (25, 8), (12, 8), (81, 0)])
def test_selection_rows_split_the_views_as_split_selection_does(lf, n_views, n):
    rest, rows = selection_rows(n_views, n)
    if rows is None:
        assert n == 0 or n_views < 2 * n
        assert np.array_equal(rest, np.arange(n_views))
        return
    assert len(rows) == n and not set(rest) & set(rows) and set(rest) | set(rows) == set(range(n_views))
    views = ViewSet.from_lightfield(lf, views=np.arange(n_views) % lf.n_views)
    pool, sel = split_selection(views, n)
    assert np.array_equal(pool.index, views.index[rest]) and np.array_equal(sel.index, views.index[rows])

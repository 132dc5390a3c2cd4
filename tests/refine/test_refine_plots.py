"""The refinement figures (lift_nb.refine.plots, notebook 06) draw what they are given: counts,
positions and colours of their artists are checked against independent computations."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lift_nb.errors import LiftDataError  # noqa: E402
from lift_nb.refine import plots  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_refinement_curves_mark_the_kept_step_of_every_run():
    steps = 15
    rng = np.random.default_rng(1)
    runs = {name: {"losses": rng.uniform(0, 1, steps + 1), "errors": rng.uniform(0, 2, steps + 1),
                   "depth": rng.normal(0, 1, steps + 1), "best_step": best}
            for name, best in (("both", 11), ("t", 4))}
    fig = plots.refinement_curves_figure(runs)
    assert len(fig.axes) == 3
    for ax, key in zip(fig.axes, ("losses", "errors", "depth")):
        lines = ax.get_lines()
        curves = [ln for ln in lines if ln.get_marker() in ("None", None, "") and len(ln.get_xdata()) == steps + 1]
        stars = [ln for ln in lines if ln.get_marker() == "*"]
        assert len(curves) == 2 and len(stars) == 2
        for curve, star, r in zip(curves, stars, runs.values()):
            np.testing.assert_allclose(curve.get_ydata(), r[key])
            assert star.get_xdata()[0] == r["best_step"]
            assert star.get_ydata()[0] == pytest.approx(r[key][r["best_step"]])
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["both", "t"]
    # Without depth curves there are only two panels.
    no_depth = {k: {**v, "depth": None} for k, v in runs.items()}
    assert len(plots.refinement_curves_figure(no_depth).axes) == 2
    with pytest.raises(LiftDataError, match="empty"):
        plots.refinement_curves_figure({})


def test_joint_render_figure_shows_the_absolute_difference_to_the_target():
    rng = np.random.default_rng(2)
    H, W = 12, 16
    target = rng.uniform(0, 1, (H, W, 3))
    renders = {"before": rng.uniform(0, 1, (H, W, 3)), "after": np.clip(target + 0.01, 0, 1)}
    mask = rng.uniform(size=(H, W)) > 0.5
    fig = plots.joint_render_figure(target, renders, mask=mask)
    image_axes = [ax for ax in fig.axes if ax.images]
    assert len(image_axes) == 6  # target, mask and two renders with their differences (+ a colour bar)
    titled = {ax.get_title(): ax for ax in image_axes}
    for name, img in renders.items():
        np.testing.assert_allclose(titled[name].images[0].get_array(), img)
        diff = np.abs(img - target).mean(axis=2)
        (ax,) = [a for t, a in titled.items() if t == f"|diff|, mean {diff.mean():.4f}"]
        np.testing.assert_allclose(ax.images[0].get_array(), diff)
    np.testing.assert_array_equal(titled["mask"].images[0].get_array(), mask.astype(float))
    with pytest.raises(LiftDataError, match="shape"):
        plots.joint_render_figure(target, {"bad": np.zeros((H, W + 1, 3))})

"""The depth picture of ``r2f render`` carries a colour scale in metres."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from r2f.viz.scene_plot import SCALE_WIDTH_PX, colorize_depth, depth_with_scale


def test_depth_picture_keeps_its_pixels_and_gains_a_colour_bar() -> None:
    depth = np.tile(np.linspace(0.2, 3.0, 160, dtype=np.float32), (120, 1))
    depth[:10, :10] = np.inf  # no return: black
    out = depth_with_scale(depth, 3.5)
    assert out.shape == (120, 160 + SCALE_WIDTH_PX, 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[:, :160], colorize_depth(depth, 3.5))
    bar = out[:, 160:].reshape(-1, 3).astype(int)
    for t in (0.0, 1.0):  # both ends of the scale are drawn
        want = (np.asarray(plt.get_cmap("turbo")(t)[:3]) * 255).astype(int)
        assert np.min(np.abs(bar - want).sum(axis=1)) <= 12, t
    assert (out[:, 160:] < 60).all(axis=2).any()  # tick labels (dark text) are drawn

"""plot.render: MuJoCo offscreen frames of a Scene with task geometry markers (skipped without GL)."""

import numpy as np
import pytest

from jcbp import kin, plot


def test_render_draws_the_scene_and_the_task_points():
    scene = kin.Scene(kin.System((kin.load("iiwa7"),)), (kin.Obstacle("floor", "plane", (1.5, 1.5)),))
    q = np.linspace(np.zeros(7), np.full(7, 0.5), 10)
    tip = np.stack([np.asarray(kin.frame_pose(scene.system.robots[0], x, "flange")[0]) for x in q])
    try:
        bare = plot.render(scene, q, frames=3, size=(160, 120))
    except RuntimeError as err:
        pytest.skip(str(err))
    marked = plot.render(scene, q, frames=3, size=(160, 120), points={"tip": tip + [0.15, 0, 0]}, marker=0.05)
    assert bare.shape == (3, 120, 160, 3) and bare.dtype == np.uint8
    assert bare.std() > 5  # not a blank image
    assert np.mean(bare.sum(axis=-1) < 60) < 0.01  # no black void: a sky and a lit floor behind the robot
    magenta = lambda f: np.sum((f[..., 0] > 100) & (f[..., 1] < 60) & (f[..., 2] > 100))  # noqa: E731
    assert magenta(bare[-1]) == 0 and magenta(marked[-1]) > 10  # the point marker (magenta) is drawn
    assert not np.array_equal(bare[0], bare[-1])  # the robot moves between frames
    with pytest.raises(ValueError, match="columns"):
        plot.render(scene, np.zeros((2, 3)))

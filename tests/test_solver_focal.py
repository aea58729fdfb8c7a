"""`solver.focal.estimate_focal`'s search against cost curves known in closed form.

The compiled solves are replaced by stand-ins that return each start unchanged and a cost that is a function of the
candidate camera's field of view across the image's long side alone, so the estimate the search must return is
known exactly: the vertex of a parabola in log field of view, or the typical camera where the cost keeps falling
toward an end of the range.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import bvh
import solver
from capture import COCO17, Camera
from solver import focal
from solver.objective import Observed

WIDTH, HEIGHT = 720, 1280  # portrait: the long side is the height


class _Solves:
    """`solver.solve.Solves` stand-in: ``cost(fov_deg [n]) -> [n]`` per candidate camera of the focal grid."""

    def __init__(self, cost):
        self.cost = cost
        self.calls = 0
        self.obj = SimpleNamespace(config=solver.FitConfig(), bone_names=())  # start damping; no prior bones

    def independent(self, x0, anchors, obs, pull, cams, damping):
        self.calls += 1
        fx = np.asarray(cams.f)[:, 0].astype(np.float64)
        fov = 2 * np.degrees(np.arctan(0.5 * max(WIDTH, HEIGHT) / fx))
        cost = self.cost(fov)
        return np.asarray(x0), cost, np.ones(cost.shape, bool)  # (solutions, costs, converged)


def _estimate(cost):
    model = solver.build_model(bvh.default_skeleton(), COCO17)
    n = 20
    rng = np.random.default_rng(3)
    xy = rng.uniform(200, 600, (n, len(model.kp_index), 2))
    w = np.ones((n, len(model.kp_index)))
    torso = np.tile(np.array([[300.0, 400.0], [420.0, 400.0], [320.0, 700.0], [400.0, 700.0]]), (n, 1, 1))
    camera = Camera(WIDTH, HEIGHT, 1000.0, 1000.0, WIDTH / 2, HEIGHT / 2, R_cam_world=np.diag([1.0, -1.0, -1.0]))
    solves = _Solves(cost)
    dim = 6 + 3 * model.num_free
    obs = Observed(xy, w, np.zeros((n, 0, 3)), np.zeros((n, 0)))
    return focal.estimate_focal(solves, model, camera, obs, torso, np.arange(n), dim), solves


def _focal(fov_deg: float) -> float:
    return 0.5 * max(WIDTH, HEIGHT) / np.tan(np.radians(fov_deg) / 2)


def test_the_estimate_is_the_vertex_of_a_cost_parabola_in_log_field_of_view_across_the_long_side() -> None:
    """A cost quadratic in log field of view with its minimum at 40 degrees (across the long side of a portrait
    image): the estimate is exactly the focal length of 40 degrees, from two batched solves (the facings at the
    middle field of view, then the grid)."""
    result, solves = _estimate(lambda fov: 50.0 + 300.0 * (np.log(fov) - np.log(40.0)) ** 2)
    assert not result.typical
    assert result.camera.fx == pytest.approx(_focal(40.0), rel=1e-6)
    assert result.camera.fy == result.camera.fx
    assert solves.calls == 2


@pytest.mark.parametrize("slope", [1.0, -1.0])
def test_a_cost_falling_toward_an_end_of_the_range_gives_the_typical_camera_flagged(slope: float) -> None:
    """A cost that keeps falling toward the longest (or the shortest) focal length of the range does not fix the
    focal length: the camera gets `TYPICAL_FOV_DEG` across the long side, flagged as typical."""
    result, _ = _estimate(lambda fov: 100.0 + slope * np.log(fov))
    assert result.typical
    assert result.camera.fx == pytest.approx(_focal(focal.TYPICAL_FOV_DEG), rel=1e-9)

"""Built-in motions look like a person doing them: joint limits, feet on (not through) the floor, walk moves
forward, turn turns 360 degrees; parameters and seeds do what they say. Angles are measured here from FK
positions, not from the channel values the code wrote."""

from __future__ import annotations

import numpy as np
import pytest

import bvh
import synthetic
from synthetic.motions import sole_points

FPS = 20.0


@pytest.fixture(scope="module")
def motions():
    return {name: synthetic.builtin_motion(name, duration=3.0, fps=FPS, seed=1) for name in synthetic.BUILTIN_MOTIONS}


def _flexion(pos, rot, sk, upper: str, lower: str, end: str, bend_axis: int, sign: float, rest_axis: int):
    """Signed flexion (deg) of the joint ``lower`` in ``upper``'s frame: the angle of the segment lower->end away
    from the upper segment's rest direction, in the plane whose normal is ``bend_axis``."""
    u, lo, e = sk.index(upper), sk.index(lower), sk.index(end)
    seg = pos[:, e] - pos[:, lo]
    local = np.einsum("fji,fj->fi", rot[:, u], seg)  # in the upper segment's frame
    rest = np.zeros(3)
    rest[rest_axis] = np.sign(sk.offsets[lo][rest_axis])
    other = 3 - bend_axis - rest_axis
    along = local @ rest
    across = sign * local[:, other]
    lateral = local[:, bend_axis]
    return np.degrees(np.arctan2(across, along)), np.degrees(np.arctan2(np.abs(lateral), np.hypot(along, across)))


def test_every_builtin_motion_is_listed_and_described():
    assert set(synthetic.BUILTIN_MOTIONS) >= {"walk", "jumping_jacks", "golf_swing", "squat", "arm_raises", "turn"}
    assert set(synthetic.DESCRIPTIONS) == set(synthetic.BUILTIN_MOTIONS)


@pytest.mark.parametrize("name", synthetic.BUILTIN_MOTIONS)
def test_knees_and_elbows_bend_one_way_within_limits(motions, name):
    m = motions[name]
    sk = m.skeleton
    pos, rot = m.world_transforms()
    for side in ("Left", "Right"):
        # knee: the shank swings backward (-Z of the thigh frame) from the thigh's down direction
        knee, off_plane = _flexion(pos, rot, sk, f"{side}UpLeg", f"{side}Leg", f"{side}Foot", 0, -1.0, 1)
        assert knee.min() >= -0.5 and knee.max() <= 150.0, (side, knee.min(), knee.max())
        assert off_plane.max() < 1.0  # a hinge: no sideways bend
        # elbow: the forearm swings forward (+Z of the upper-arm frame) from the arm's rest direction
        elbow, off_plane = _flexion(pos, rot, sk, f"{side}Arm", f"{side}ForeArm", f"{side}Hand", 1, 1.0, 0)
        assert elbow.min() >= -0.5 and elbow.max() <= 150.0, (side, elbow.min(), elbow.max())
        assert off_plane.max() < 1.0


@pytest.mark.parametrize("name", synthetic.BUILTIN_MOTIONS)
def test_feet_touch_and_never_go_through_the_floor(motions, name):
    m = motions[name]
    sk = m.skeleton
    pos = m.world_positions()
    sites = m.end_site_positions()
    foot_joints = [sk.index(f"{s}{p}") for s in ("Left", "Right") for p in ("Foot", "ToeBase")]
    toe_sites = [i for i, s in enumerate(sk.end_sites) if sk.names[s.parent].endswith("ToeBase")]
    lowest = np.minimum(pos[:, foot_joints, 1].min(axis=1), sites[:, toe_sites, 1].min(axis=1))
    assert lowest.min() > -0.01
    # the sole (about 2 cm under the toe joints) touches the floor in most frames; jumping jacks fly sometimes
    touching = np.mean(lowest < 0.035)
    assert touching > (0.5 if name == "jumping_jacks" else 0.95), touching
    if name == "jumping_jacks":
        assert lowest.max() > 0.05  # a real hop


def test_other_joints_stay_within_plausible_ranges(motions):
    for name, m in motions.items():
        local = m.local_rotations()
        sk = m.skeleton
        angle = np.degrees(np.arccos(np.clip((np.trace(local, axis1=-2, axis2=-1) - 1) / 2, -1, 1)))
        for j, joint in enumerate(sk.names):
            if j == 0:
                continue
            limit = 180.0 if joint.endswith("Arm") else 155.0 if joint.endswith(("Leg", "ForeArm")) else 130.0
            assert angle[:, j].max() <= limit, (name, joint, angle[:, j].max())
        head = m.world_positions()[:, sk.index("Head"), 1]
        assert head.min() > 0.8  # nobody lies down


def test_walk_moves_forward_without_sliding_the_planted_foot(motions):
    m = motions["walk"]
    root = m.world_positions()[:, 0]
    assert root[-1, 2] - root[0, 2] > 1.5  # about 0.7 m/s for 3 s, towards +Z (the facing direction)
    assert abs(root[-1, 0] - root[0, 0]) < 0.2
    assert np.all(np.diff(root[:, 2]) > -0.005)  # never backwards
    sk = m.skeleton
    pos = m.world_positions()
    for side in ("Left", "Right"):
        toe = pos[:, sk.index(f"{side}ToeBase")]
        planted = toe[:, 1] < 0.025
        speed = np.linalg.norm(np.diff(toe[:, [0, 2]], axis=0), axis=1) * FPS
        both = planted[1:] & planted[:-1]
        assert both.sum() > 5 and np.median(speed[both]) < 0.2


@pytest.mark.parametrize("name", ["squat", "golf_swing", "arm_raises"])
def test_motions_that_stand_keep_both_feet_planted(motions, name):
    """Every sole point (heel, ball, tip) stays on the floor and within 15 mm of where it started: the hips move
    over the feet, the feet do not slide (a folding abducted leg, the pelvis's turn and a heel lift once did)."""
    m = motions[name]
    joints, local = sole_points(m.skeleton)
    pos, rot = m.world_transforms()
    soles = bvh.transform_points(pos, rot, joints, local)  # [frames, 6, 3] metres
    travel = np.linalg.norm(soles[:, :, [0, 2]] - soles[:1, :, [0, 2]], axis=-1)
    assert travel.max() < 0.015, (name, travel.max())
    assert soles[..., 1].max() < 0.015, (name, soles[..., 1].max())


def test_turn_turns_360_degrees_in_place(motions):
    m = motions["turn"]
    sk = m.skeleton
    pos = m.world_positions()
    across = pos[:, sk.index("LeftUpLeg")] - pos[:, sk.index("RightUpLeg")]
    heading = np.unwrap(np.arctan2(-across[:, 2], across[:, 0]))
    total = np.degrees(heading[-1] - heading[0])
    assert abs(abs(total) - 360.0) < 3.0
    assert np.all(np.sign(np.diff(heading)) * np.sign(total) >= -1e-9)  # one way only
    root = pos[:, 0]
    assert np.max(np.linalg.norm(root[:, [0, 2]] - root[0, [0, 2]], axis=1)) < 0.1


def test_parameters_and_seed():
    a = synthetic.builtin_motion("walk", duration=2.0, fps=25.0, seed=4)
    b = synthetic.builtin_motion("walk", duration=2.0, fps=25.0, seed=4)
    c = synthetic.builtin_motion("walk", duration=2.0, fps=25.0, seed=5)
    assert a.num_frames == 50 and a.fps == 25.0
    assert np.array_equal(a.values, b.values)
    assert not np.allclose(a.values, c.values)
    assert a.skeleton.same_hierarchy(bvh.default_skeleton())
    fast = synthetic.builtin_motion("walk", duration=2.0, fps=25.0, speed=2.0, seed=4)
    assert fast.world_positions()[-1, 0, 2] > 1.6 * a.world_positions()[-1, 0, 2]


@pytest.mark.parametrize(
    "kwargs", [{"name": "moonwalk"}, {"name": "walk", "fps": 0.0}, {"name": "walk", "speed": -1.0}]
)
def test_bad_motion_options(kwargs):
    with pytest.raises(synthetic.SyntheticError) as err:
        synthetic.builtin_motion(**kwargs)
    if kwargs["name"] == "moonwalk":
        assert "walk, jumping_jacks" in str(err.value)

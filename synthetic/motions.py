"""Built-in procedural motions on `bvh.default_skeleton()`.

Conventions: the default skeleton's (metres, Y up, floor at y = 0, the figure faces +Z and its left is +X). Every
joint angle is a sum of smooth periodic functions of a phase (``phase = speed * t / period``); nothing is copied
from recorded data. Angles below are degrees with these signs, in each joint's parent frame at the T-pose:

- hips (thigh): flexion forward positive; knees: flexion (shank backward) positive, never negative;
- ankles: plantarflexion (toes down) positive; toes: extension (toes up) positive;
- shoulders (upper arm): ``abduction`` 0 = arm hanging at the side, 90 = T-pose, 180 = overhead; ``flexion``
  swings the arm forward; elbows: flexion positive, never negative;
- spine: forward lean positive, twist (about up) positive turns the chest to the figure's left.

Right-side rotations are the mirror images (through the x = 0 plane) of left-side ones. After the pose, the root is
lifted frame by frame so that the lowest sole point (under the heel, the ball and the tip of each foot) touches the
floor; jumping jacks add a flight height on top. The root's horizontal translation of the walk, the squat and the
golf swing is integrated from the stance feet (the walk's stance foot; both feet in the squat, whose hips move back
as they go down, and in the golf swing, whose pelvis turns over legs that keep their heading), so that planted feet
do not slide. ``seed`` varies amplitudes, timing and left/right asymmetry by a few percent.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import bvh
from bvh.rotations import axis_rotation

from .errors import SyntheticError

BUILTIN_MOTIONS: tuple[str, ...] = ("walk", "jumping_jacks", "golf_swing", "squat", "arm_raises", "turn")
DESCRIPTIONS: dict[str, str] = {
    "walk": "walking forward (+Z) at about 0.85 m/s, arms swinging, planted feet do not slide",
    "jumping_jacks": "jumping jacks: arms overhead and legs apart, with a small hop, 1.3 s per jack",
    "golf_swing": "a golf swing from address: slow backswing, fast downswing, follow-through, 3 s per swing",
    "squat": "body-weight squats to thighs horizontal, arms forward, feet flat, 3 s per squat",
    "arm_raises": "both arms raised sideways to overhead and lowered (the right slightly late), 4 s per raise",
    "turn": "a 360-degree turn in place over the whole duration, with small stepping",
}

_MIRROR = np.diag([-1.0, 1.0, 1.0])
Rotations = dict[str, np.ndarray]


def _r(axis: int, deg: np.ndarray) -> np.ndarray:
    return axis_rotation(axis, np.deg2rad(np.asarray(deg, dtype=np.float64)))


def _mm(*mats: np.ndarray) -> np.ndarray:
    out = mats[0]
    for m in mats[1:]:
        out = out @ m
    return out


def _mirror(rot: np.ndarray) -> np.ndarray:
    return _MIRROR @ rot @ _MIRROR


def _bump(phase: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A smooth periodic bump (period 1) peaking at 1 at ``centre``, about Gaussian with std ``width`` cycles."""
    return np.exp(-(1.0 - np.cos(2 * np.pi * (phase - centre))) / (2 * np.pi * width) ** 2)


def _leg(hip_flex: np.ndarray, hip_abd: np.ndarray, knee: np.ndarray, ankle: np.ndarray, toe: np.ndarray) -> tuple:
    """Left-leg local rotations (UpLeg, Leg, Foot, ToeBase); the ankle also undoes the hip's abduction (sole flat)."""
    return (
        _mm(_r(0, -hip_flex), _r(2, hip_abd)),
        _r(0, knee),
        _mm(_r(2, -hip_abd), _r(0, ankle)),
        _r(0, -toe),
    )


def _arm(abd: np.ndarray, flex: np.ndarray, cross: np.ndarray, elbow: np.ndarray) -> tuple:
    """Left-arm local rotations (Arm, ForeArm); ``cross`` brings the arm across the body (horizontal adduction)."""
    return _mm(_r(1, -cross), _r(0, -flex), _r(2, -(90.0 - abd))), _r(1, -elbow)


def _set_side(rot: Rotations, side: str, names: tuple[str, ...], mats: tuple) -> None:
    for name, m in zip(names, mats, strict=True):
        rot[side + name] = m if side == "Left" else _mirror(m)


_LEG = ("UpLeg", "Leg", "Foot", "ToeBase")
_ARM = ("Arm", "ForeArm")


class _Params:
    """Seeded small variations: ``v(x)`` multiplies by 1 +- a few percent, ``dt()`` a phase shift in cycles."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def v(self, amount: float = 0.05) -> float:
        return float(1.0 + amount * self.rng.uniform(-1.0, 1.0))

    def dt(self, amount: float = 0.02) -> float:
        return float(amount * self.rng.uniform(-1.0, 1.0))


def _zeros(t: np.ndarray) -> np.ndarray:
    return np.zeros_like(t)


# --- the motions ------------------------------------------------------------------------------------------------
def _walk(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    phase = speed * t / 1.1 + p.dt(0.1)
    rot: Rotations = {}
    for side, shift, amp in (("Left", 0.0, p.v()), ("Right", 0.5 + p.dt(), p.v())):
        q = phase + shift
        hip = 7.0 + 23.0 * amp * np.cos(2 * np.pi * (q + 0.08))
        knee = 4.0 + 14.0 * _bump(q, 0.12, 0.06) + 58.0 * amp * _bump(q, 0.72, 0.085)
        flat = 0.5 + 0.5 * _bump(q, 0.28, 0.16)  # the foot is kept flat in stance, half-way in swing
        ankle = flat * (hip - knee) + 18.0 * _bump(q, 0.6, 0.05) - 8.0 * _bump(q, 0.0, 0.04)
        toe = 25.0 * _bump(q, 0.58, 0.04)
        _set_side(rot, side, _LEG, _leg(hip, 2.0 + _zeros(t), knee, ankle, toe))
        arm_q = q + 0.5  # the arm swings with the opposite leg
        flex = 2.0 - 16.0 * amp * np.cos(2 * np.pi * (arm_q + 0.58))
        elbow = 18.0 + 10.0 * np.cos(2 * np.pi * (arm_q + 0.58))
        _set_side(rot, side, _ARM, _arm(8.0 + _zeros(t), flex, 4.0 + _zeros(t), elbow))
    yaw = 5.0 * np.cos(2 * np.pi * phase)
    rot["Hips"] = _mm(_r(1, yaw), _r(0, 3.0 + _zeros(t)), _r(2, 3.0 * np.cos(4 * np.pi * phase)))
    rot["Spine"] = _r(1, -0.6 * yaw)
    rot["Spine1"] = _r(1, -0.4 * yaw)
    stance = np.stack([_bump(phase + shift, 0.3, 0.1) for shift in (0.0, 0.5)], axis=1)
    return rot, np.zeros_like(t), stance


def _jumping_jacks(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    phase = speed * t / 1.3 + p.dt(0.1)
    open_ = 0.5 - 0.5 * np.cos(2 * np.pi * phase)
    rot: Rotations = {}
    for side, lag, amp in (("Left", 0.0, p.v()), ("Right", p.dt(0.015), p.v())):
        o = 0.5 - 0.5 * np.cos(2 * np.pi * (phase + lag))
        landing = _bump(phase + lag, 0.38, 0.05) + _bump(phase + lag, 0.88, 0.05)
        knee = 6.0 + 24.0 * landing
        hip = 3.0 + 0.5 * knee
        _set_side(rot, side, _LEG, _leg(hip, 3.0 + 14.0 * amp * o, knee, hip - knee, _zeros(t)))
        _set_side(rot, side, _ARM, _arm(8.0 + 157.0 * amp * o, 5.0 + 10.0 * o, _zeros(t), 12.0 - 6.0 * o))
    rot["Spine1"] = _r(0, 3.0 * (1 - open_))
    rot["Head"] = _r(0, -3.0 * open_)
    hop = 0.06 * p.v() * (_bump(phase, 0.25, 0.05) + _bump(phase, 0.75, 0.05))
    return rot, hop, None


def _golf_swing(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    phase = speed * t / 3.0 + p.dt(0.02)
    s = -_bump(phase, 0.42, 0.11) + p.v() * _bump(phase, 0.68, 0.06)  # -1 top of backswing, +1 follow-through
    twist = 80.0 * p.v() * s
    pelvis_pitch = 20.0
    rot: Rotations = {}
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        lead = np.maximum(sgn * s, 0.0) ** 2  # this arm's side of the swing
        trail = np.maximum(-sgn * s, 0.0) ** 2
        # both knees flex alike at either end of the swing (one flexing alone lifted its foot off the floor)
        knee = 20.0 + 4.0 * (lead + trail)
        # the pelvis's turn carries the hip joint forward or back (about 0.09 m sin(yaw)); the thigh leans the
        # other way over the leg's height (about 0.8 m), so that the foot stays where it is
        hip = 30.0 + 2.0 * (lead + trail) + sgn * np.rad2deg(np.arcsin(0.09 * np.sin(np.deg2rad(0.35 * twist)) / 0.8))
        ankle = hip - pelvis_pitch - knee  # feet flat (a heel lifted at the top of the backswing stood the whole
        # figure on one toe tip, both other feet's sole points 86 mm off the floor)
        _set_side(rot, side, _LEG, _leg(hip, 6.0 + _zeros(t), knee, ankle, _zeros(t)))
        flex = 40.0 + 70.0 * s**2
        cross = 32.0 + 30.0 * np.clip(-sgn * s, -0.3, 1.0)
        elbow = 8.0 + 85.0 * lead
        _set_side(rot, side, _ARM, _arm(5.0 + _zeros(t), flex, cross, elbow))
    # the chest turns with the arms; the left side of the world is +X, a right-handed backswing turns right (-)
    rot["Hips"] = _mm(_r(1, 0.35 * twist), _r(0, pelvis_pitch + _zeros(t)))
    # the pelvis turns over the legs: each thigh turns back by the pelvis's yaw (the legs keep their own heading)
    pitch = _r(0, pelvis_pitch + _zeros(t))
    counter = np.swapaxes(pitch, -1, -2) @ _r(1, -0.35 * twist) @ pitch
    for side in ("Left", "Right"):
        rot[side + "UpLeg"] = counter @ rot[side + "UpLeg"]
    rot["Spine"] = _mm(_r(0, 12.0 + _zeros(t)), _r(1, 0.35 * twist))
    rot["Spine1"] = _mm(_r(0, 10.0 + _zeros(t)), _r(1, 0.3 * twist))
    rot["Neck"] = _mm(_r(1, -0.6 * twist), _r(0, 10.0 + _zeros(t)))
    rot["Head"] = _r(0, 15.0 + _zeros(t))
    return rot, np.zeros_like(t), np.ones((t.size, 2))


def _squat(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    phase = speed * t / 3.0 + p.dt(0.05)
    depth = (0.5 - 0.5 * np.cos(2 * np.pi * phase)) * p.v(0.08)
    rot: Rotations = {}
    pelvis_pitch = 25.0 * depth
    leg_amp = p.v(0.03)  # both legs alike (legs that differ lift one foot off the floor); the arms differ
    for side, amp in (("Left", p.v(0.03)), ("Right", p.v(0.03))):
        thigh = 90.0 * depth * leg_amp  # thigh's forward angle from vertical
        knee = thigh + 35.0 * depth
        hip = thigh + pelvis_pitch
        ankle = hip - pelvis_pitch - knee  # feet flat
        # no hip abduction: an abducted leg that folds brings its foot in (88 mm at the bottom), a sliding foot
        _set_side(rot, side, _LEG, _leg(hip, _zeros(t), knee, ankle, _zeros(t)))
        _set_side(rot, side, _ARM, _arm(6.0 + _zeros(t), 10.0 + 80.0 * depth * amp, 8.0 * depth, 5.0 + 5.0 * depth))
    rot["Hips"] = _r(0, pelvis_pitch)
    rot["Spine"] = _r(0, 10.0 * depth)
    rot["Spine1"] = _r(0, 8.0 * depth)
    rot["Neck"] = _r(0, -20.0 * depth)
    return rot, np.zeros_like(t), np.ones((t.size, 2))  # both feet planted: the hips move back as they go down


def _arm_raises(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    phase = speed * t / 4.0 + p.dt(0.05)
    rot: Rotations = {}
    for side, lag, amp in (("Left", 0.0, p.v()), ("Right", 0.04 + p.dt(0.02), p.v())):
        up = 0.5 - 0.5 * np.cos(2 * np.pi * (phase - lag))
        _set_side(rot, side, _ARM, _arm(8.0 + 158.0 * amp * up, 4.0 + 8.0 * up, _zeros(t), 6.0 + 6.0 * up))
        rot[side + "Shoulder"] = _r(2, (1 if side == "Left" else -1) * 10.0 * up**2)
        _set_side(rot, side, _LEG, _leg(2.0 + _zeros(t), 4.0 + _zeros(t), 4.0 + _zeros(t), -2.0 + _zeros(t), _zeros(t)))
    rot["Head"] = _r(0, -4.0 * (0.5 - 0.5 * np.cos(2 * np.pi * phase)))
    return rot, np.zeros_like(t), None


def _turn(t: np.ndarray, speed: float, p: _Params) -> tuple[Rotations, np.ndarray, np.ndarray | None]:
    total = max(float(t[-1]), 1e-9)
    s = t / total
    yaw = 360.0 * (s - np.sin(2 * np.pi * s) / (2 * np.pi))  # 0 -> 360 degrees, at rest at both ends
    envelope = np.sin(np.pi * s) ** 2
    step = 1.6 * speed * t + p.dt(0.1)
    rot: Rotations = {}
    for side, shift, amp in (("Left", 0.0, p.v()), ("Right", 0.5, p.v())):
        lift = envelope * _bump(step + shift, 0.25, 0.09) * amp
        hip = 2.0 + 18.0 * lift
        knee = 4.0 + 32.0 * lift
        _set_side(rot, side, _LEG, _leg(hip, 4.0 + _zeros(t), knee, hip - knee, _zeros(t)))
        _set_side(rot, side, _ARM, _arm(12.0 + 4.0 * envelope, 5.0 + _zeros(t), _zeros(t), 15.0 + 10 * envelope))
    rot["Hips"] = _r(1, yaw)
    rot["Neck"] = _r(1, 10.0 * np.sin(2 * np.pi * s))  # the head leads the turn a little
    return rot, np.zeros_like(t), None


_BUILDERS: dict[str, Callable[[np.ndarray, float, _Params], tuple[Rotations, np.ndarray, np.ndarray | None]]] = {
    "walk": _walk,
    "jumping_jacks": _jumping_jacks,
    "golf_swing": _golf_swing,
    "squat": _squat,
    "arm_raises": _arm_raises,
    "turn": _turn,
}


# --- assembly ---------------------------------------------------------------------------------------------------
def sole_points(skeleton: bvh.Skeleton) -> tuple[list[int], np.ndarray]:
    """Points on the soles of the default skeleton's feet: ``(joints [6], local offsets [6, 3])`` (metres).

    Heel under the ankle, ball under the toe joint, tip under the toe End Site; all at y = 0 in the rest pose.
    """
    rest = skeleton.rest_positions()
    joints, local = [], []
    for side in ("Left", "Right"):
        foot, toe = skeleton.index(side + "Foot"), skeleton.index(side + "ToeBase")
        tip = next(s.offset for s in skeleton.end_sites if s.parent == toe)
        joints += [foot, toe, toe]
        local += [
            (0.0, -rest[foot][1], -0.035),
            (0.0, -rest[toe][1], 0.0),
            (0.0, -rest[toe][1], float(tip[2])),
        ]
    return joints, np.asarray(local)


def builtin_motion(
    name: str, *, duration: float = 4.0, fps: float = 30.0, speed: float = 1.0, seed: int = 0
) -> bvh.Motion:
    """A built-in motion on `bvh.default_skeleton()` (see the module docstring for conventions).

    Args:
        name: one of `BUILTIN_MOTIONS`.
        duration: seconds; the motion has ``max(2, round(duration * fps))`` frames.
        fps: frames per second.
        speed: tempo multiplier (2.0 = twice as fast); the turn always makes one full turn over the duration.
        seed: varies amplitudes, timing and left/right asymmetry slightly; the same seed gives the same motion.

    Raises SyntheticError for an unknown name (listing the valid ones) or non-positive duration/fps/speed.
    """
    if name not in _BUILDERS:
        raise SyntheticError(f"unknown motion {name!r}; valid: {', '.join(BUILTIN_MOTIONS)}")
    for label, value in (("duration", duration), ("fps", fps), ("speed", speed)):
        if not (np.isfinite(value) and value > 0):
            raise SyntheticError(f"motion {label} must be a positive number, got {value!r}")
    skeleton = bvh.default_skeleton()
    frames = max(2, round(duration * fps))
    t = np.arange(frames) / fps
    rot_by_name, hop, stance = _BUILDERS[name](t, speed, _Params(seed))
    rotations = np.broadcast_to(np.eye(3), (frames, skeleton.num_joints, 3, 3)).copy()
    for joint, mats in rot_by_name.items():
        rotations[:, skeleton.index(joint)] = mats
    root_pos = np.zeros((frames, 3))
    trial = bvh.Motion.from_rotations(skeleton, root_pos, rotations, 1.0 / fps)
    positions, world_rot = trial.world_transforms()
    joints, local = sole_points(skeleton)
    soles = bvh.transform_points(positions, world_rot, joints, local)  # [frames, 6, 3]
    if stance is not None:
        root_pos[:, [0, 2]] = _stance_translation(soles, stance, fps)
    root_pos[:, 1] = -soles[:, :, 1].min(axis=1) + hop
    return bvh.Motion.from_rotations(skeleton, root_pos, rotations, 1.0 / fps)


def _stance_translation(soles: np.ndarray, stance: np.ndarray, fps: float) -> np.ndarray:
    """Root (x, z) per frame ``[frames, 2]`` that keeps the stance foot still on the floor.

    ``soles [frames, 6, 3]`` (three per foot, left first), ``stance [frames, 2]`` how much each foot carries the
    body. The root moves opposite to the stance feet's velocity relative to the root, integrated from 0.
    """
    w = stance / stance.sum(axis=1, keepdims=True)
    feet = soles.reshape(soles.shape[0], 2, 3, 3).mean(axis=2)[..., [0, 2]]  # [frames, 2 feet, (x, z)]
    vel = np.gradient(feet, axis=0) * fps
    root_vel = -np.einsum("fp,fpc->fc", w, vel)
    out = np.zeros((soles.shape[0], 2))
    out[1:] = np.cumsum(0.5 * (root_vel[1:] + root_vel[:-1]), axis=0) / fps
    return out

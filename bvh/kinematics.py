"""Forward kinematics over a hierarchy in topological order. numpy or jax (differentiable).

A joint's world transform is ``T_world_parent @ [R_parent_joint | t_parent_joint]``: the world rotation is
``R_world_joint = R_world_parent @ R_parent_joint`` and the world position is
``p_joint = p_parent + R_world_parent @ t_parent_joint``, where ``t_parent_joint`` is the OFFSET (or the position
channels that replace it). Units are those of the translations given.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ._xp import namespace


def forward_kinematics(parents: Sequence[int], local_rotations: Any, local_translations: Any) -> tuple[Any, Any]:
    """World positions and rotations of every joint.

    Args:
        parents: parent index per joint ``[joints]`` (-1 for roots), ``parents[j] < j``.
        local_rotations: ``R_parent_joint`` ``[..., joints, 3, 3]``.
        local_translations: ``t_parent_joint`` ``[..., joints, 3]`` (broadcast against the rotations' batch).

    Returns:
        ``(positions [..., joints, 3], rotations [..., joints, 3, 3])`` in the roots' parent frame (the world).

    The loop over joints is unrolled on purpose: it is faster under jit than gathers for the 20-70 joints of a
    body, and works unchanged on numpy arrays of any batch shape.
    """
    xp = namespace(local_rotations, local_translations)
    positions: list[Any] = []
    rotations: list[Any] = []
    for j, p in enumerate(parents):
        r_local = local_rotations[..., j, :, :]
        t_local = local_translations[..., j, :]
        if p < 0:
            rotations.append(r_local)
            positions.append(xp.broadcast_to(t_local, r_local.shape[:-2] + (3,)))
        else:
            r_parent = rotations[p]
            rotations.append(xp.matmul(r_parent, r_local))
            positions.append(positions[p] + xp.einsum("...ij,...j->...i", r_parent, t_local))
    return xp.stack(positions, axis=-2), xp.stack(rotations, axis=-3)


def transform_points(world_positions: Any, world_rotations: Any, joints: Sequence[int], local_points: Any) -> Any:
    """Points fixed in joints' frames, in the world: ``p_joint + R_world_joint @ local`` ``[..., points, 3]``.

    Args:
        world_positions: ``[..., joints, 3]``; world_rotations: ``[..., joints, 3, 3]``.
        joints: the joint each point is attached to ``[points]``.
        local_points: offsets in the joints' frames ``[points, 3]`` (End Sites, keypoint offsets).
    """
    xp = namespace(world_positions, world_rotations, local_points)
    idx = list(joints)
    rot = world_rotations[..., idx, :, :]
    return world_positions[..., idx, :] + xp.einsum("...pij,pj->...pi", rot, local_points)

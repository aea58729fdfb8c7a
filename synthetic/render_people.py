"""Rendering several bodies seen by one camera into one video (`synthetic.render.Renderer` per body).

Every body wears the same marker colours (`capture.markers.marker_colors`); the bodies themselves are tinted
differently (`BODY_TINTS`, as people wear different clothes), which a detector may use to tell, within one frame,
which markers lie on one body, as a learned detector uses appearance. Nothing carries an identity from frame to
frame: following the people is the tracker's job (`capture.people_tracker`, which uses no appearance). Each frame, the
body primitives of all bodies are drawn far to near together (one painter's algorithm over everyone), then every
marker that no nearer part of its own body (`Renderer.marker_visible`) or of another body (`hidden_by`) hides,
nearest last. The floor grid is the first body's (the bodies share one floor). Conventions as `synthetic.render`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .errors import SyntheticError
from .render import Renderer, _covered, draw_items, write_frames

BODY_TINTS = ((120.0, 140.0, 200.0), (205.0, 150.0, 110.0), (120.0, 190.0, 120.0))
"""Body colours (RGB, before shading) of person 1, 2, 3: blue, warm and green greys, each well away from the
background's neutral grey and from one another in chromaticity (shading scales them, keeping their hue)."""


def _inside_quads(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """``[frames, keypoints]`` True where a point ``xy [frames, keypoints, 2]`` is inside the convex quadrilateral
    ``quads [frames, 4, 2]`` of its frame (either winding)."""
    a = quads[:, None, :, :]  # [F, 1, 4, 2]
    b = np.roll(quads, -1, axis=1)[:, None]
    p = xy[:, :, None, :]
    cross = (b[..., 0] - a[..., 0]) * (p[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (p[..., 0] - a[..., 0])
    with np.errstate(invalid="ignore"):
        return np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)


def hidden_by(mine: Renderer, other: Renderer) -> np.ndarray:
    """``[frames, keypoints]`` True where a marker of ``mine`` is behind a part of ``other``'s body (a bone capsule,
    the torso or the head) whose front is nearer the camera than the marker's body surface."""
    xy = mine.keypoints_xy
    front = mine._kz - mine.body.keypoint_radius[None, :] - 0.01 * mine.frame.stature
    none = np.zeros((mine.layout.num_keypoints, len(other.body.bone_radius)), dtype=bool)
    hidden = np.zeros(xy.shape[:2], dtype=bool)
    for lo in range(0, mine.num_frames, 256):
        sl = slice(lo, lo + 256)
        hidden[sl] = _covered(xy[sl], other._bone_px[sl], other._bone_z[sl], other._bone_r_px[sl],
                              other.body.bone_radius, front[sl], none)  # fmt: skip
    with np.errstate(invalid="ignore"):
        if other._torso is not None:
            px, z, _, _ = other._torso
            near = (z.mean(axis=1) - other.body.torso_radius)[:, None] < front
            hidden |= _inside_quads(xy, px) & near
        if other._head is not None:
            hpx, hz, hr, _ = other._head
            inside = np.linalg.norm(xy - hpx[:, None], axis=-1) < hr[:, None]
            hidden |= inside & ((hz - other.body.head_radius)[:, None] < front)
    return hidden


class PeopleRenderer:
    """Renders several bodies (one `Renderer` each, all with the same camera) into one image per frame.

    Attributes:
        renderers: one per body, in order; each one's ``marker_visible`` ``[frames, keypoints]`` also accounts for
            the other bodies.
    """

    def __init__(self, renderers: Sequence[Renderer]) -> None:
        if not renderers:
            raise SyntheticError("nobody to render")
        frames = {r.num_frames for r in renderers}
        sizes = {(r.camera.width, r.camera.height) for r in renderers}
        if len(frames) != 1 or len(sizes) != 1:
            raise SyntheticError("the bodies of one render need the same number of frames and the same image size")
        self.renderers = list(renderers)
        self.num_frames = renderers[0].num_frames
        self.camera = renderers[0].camera
        hidden = [np.zeros_like(r.marker_visible) for r in self.renderers]
        for i, mine in enumerate(self.renderers):
            for j, other in enumerate(self.renderers):
                if i != j:
                    hidden[i] |= hidden_by(mine, other)
        for r, h in zip(self.renderers, hidden, strict=True):
            r.marker_visible = r.marker_visible & ~h

    def render(self, i: int) -> np.ndarray:
        """Frame ``i`` as a BGR image ``[height, width, 3]`` uint8."""
        import cv2

        items: list[tuple[float, int, tuple]] = []
        for n, r in enumerate(self.renderers):
            drawn, depths = r.draw_list(i)
            items += [(d, n, item) for d, item in zip(depths, drawn, strict=True)]
        items.sort(key=lambda e: (-e[0], e[1]))  # far to near; a stable order between bodies at equal depth
        img = self.renderers[0].background.copy()
        draw_items(img, [item for _, _, item in items])
        markers = []
        for r in self.renderers:
            centres = np.round(np.nan_to_num(r.keypoints_xy[i]) - 0.5).astype(np.int64)
            for k in np.nonzero(r.marker_visible[i])[0]:
                colour = tuple(int(v) for v in r.colors_rgb[k][::-1])
                markers.append((float(r._kz[i, k]), tuple(centres[k].tolist()), colour, r.marker_radius))
        markers.sort(key=lambda m: -m[0])
        for _, centre, colour, radius in markers:
            cv2.circle(img, centre, radius, colour, -1, cv2.LINE_8)
        return img

    def write_video(self, path: str, fps: float, progress: Callable[[int], None] | None = None) -> None:
        """Write every frame to ``path`` (mp4v). SyntheticError when OpenCV cannot open the writer."""
        write_frames(path, fps, (self.camera.width, self.camera.height), self.num_frames, self.render, progress)

"""The preview of several people: the video with everyone's keypoints and fit, beside everyone seen from above.

Each person has a colour (`PERSON_BGR`, the colours `monocap view` gives its files, in the order of the people's
identities) and a label (``person 2``) above their head. Left: the input frame with each person's detected
keypoints (dots and the layout's edges) and fitted skeleton re-projected through the shared camera (lines), in
their colour. Right: a panel as tall as the video and as wide, showing the fitted joints of everyone from above
(world X-Z, the floor plane), turned so that the camera is at the bottom looking up the panel, with a 1 m grid;
its scale is fixed for the whole clip (everyone's joints over every frame fit inside), so the people's distances
are comparable from frame to frame. Frames are streamed; sizes are made even as `monocap.preview` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .preview import PANEL_BGR, _point, write_beside_panel

PERSON_BGR = ((58, 131, 232), (232, 142, 58), (107, 196, 92), (168, 79, 217), (58, 210, 232), (232, 107, 143))
"""BGR of person 1, 2, ... (the RGB colours #e8833a, #3a8ee8, #5cc46b, #d94fa8, #e8d23a, #8f6be8 of the viewer),
repeating after six."""
GRID_BGR = (70, 70, 70)
MARGIN = 0.1


def person_colour(index: int) -> tuple[int, int, int]:
    """The colour of the ``index``-th person (0-based, in order of identity)."""
    return PERSON_BGR[index % len(PERSON_BGR)]


class TopView:
    """World points -> panel pixels seen from above (see the module), fixed for a clip.

    ``col = panel / 2 + scale * (g . right - centre_u)``, ``row = panel / 2 - scale * (g . forward - centre_v)``
    where ``g`` is a point's (x, z), ``forward`` the camera's viewing direction on the floor and ``right`` the
    floor direction to its right.
    """

    def __init__(self, worlds: list[np.ndarray], camera: Any, panel: int) -> None:
        view = np.asarray(camera.R_cam_world)[2]  # the camera's viewing direction in the world
        f = np.array([view[0], view[2]])
        self.forward = f / max(float(np.linalg.norm(f)), 1e-9)
        self.right = np.array([-self.forward[1], self.forward[0]])
        pts = np.concatenate([w.reshape(-1, 3) for w in worlds])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        ground = pts[:, [0, 2]] if len(pts) else np.zeros((1, 2))
        u, v = ground @ self.right, ground @ self.forward
        self.centre = np.array([(u.min() + u.max()) / 2, (v.min() + v.max()) / 2])
        self.panel = panel
        self.scale = panel * (1 - 2 * MARGIN) / max(float(u.max() - u.min()), float(v.max() - v.min()), 1.0)
        self.lo, self.hi = ground.min(axis=0) - panel / self.scale, ground.max(axis=0) + panel / self.scale

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Panel pixels ``[..., 2]`` of world points ``[..., 3]``."""
        g = np.asarray(points)[..., [0, 2]]
        a, b = g @ self.right - self.centre[0], g @ self.forward - self.centre[1]
        return np.stack([self.panel / 2 + self.scale * a, self.panel / 2 - self.scale * b], axis=-1)

    def grid(self, cv2: Any, side: np.ndarray) -> None:
        """Lines every metre along world X and Z over the panel."""
        for axis in (0, 1):
            for m in range(int(np.floor(self.lo[axis])), int(np.ceil(self.hi[axis])) + 1):
                a, b = np.zeros(3), np.zeros(3)
                a[2 * axis], b[2 * axis] = m, m
                a[2 - 2 * axis], b[2 - 2 * axis] = self.lo[1 - axis], self.hi[1 - axis]
                pa, pb = _point(self(a)), _point(self(b))
                if pa is not None and pb is not None:
                    cv2.line(side, pa, pb, GRID_BGR, 1)


def _skeleton(cv2: Any, image: np.ndarray, pts: np.ndarray, parents: Any, colour: Any, thickness: int) -> None:
    for j, p in enumerate(parents):
        a = _point(pts[j])
        if a is not None and p >= 0 and (b := _point(pts[p])) is not None:
            cv2.line(image, a, b, colour, thickness, cv2.LINE_AA)


def preview_people(job: Any, people: list[Any], results: dict[int, Any], out: str, progress: Any = None) -> int:
    """Write the preview mp4 ``out`` (a temporary path; the caller renames it) of ``people`` (`PersonTrack`) and
    their ``results`` (by identity) over the frames of ``job``'s video; returns the frames written."""
    import cv2

    from .errors import MonocapError
    from .video_job import preview_frames

    frames = people[0].track.num_frames
    worlds = {p.id: results[p.id].motion.world_positions() for p in people}
    camera = results[people[0].id].camera
    fitted = {p.id: results[p.id].camera.project(worlds[p.id]) for p in people}
    parents = {p.id: results[p.id].motion.skeleton.parents for p in people}
    views: list[TopView] = []  # fixed at the first frame, when the panel's size is known

    def draw(t: int, image: np.ndarray, panel: int) -> np.ndarray:
        if not views:
            views.append(TopView(list(worlds.values()), camera, panel))
        view = views[0]
        h, w = image.shape[:2]
        side = np.empty((h, panel, 3), dtype=np.uint8)
        side[:] = PANEL_BGR
        view.grid(cv2, side)
        font = max(0.4, h / 1000)
        cv2.putText(side, "from above (1 m grid), camera below", (6, int(40 * font)), cv2.FONT_HERSHEY_SIMPLEX,
                    font, (160, 160, 160), 1, cv2.LINE_AA)  # fmt: skip
        for n, p in enumerate(people):
            colour = person_colour(n)
            sx, sy = w / p.track.width, h / p.track.height
            xy = p.track.xy[t] * np.array([sx, sy])
            for a, b in p.track.layout.edge_indices:
                if (pa := _point(xy[a])) is not None and (pb := _point(xy[b])) is not None:
                    cv2.line(image, pa, pb, colour, 1, cv2.LINE_AA)
            for q in xy:
                if (pq := _point(q)) is not None:
                    cv2.circle(image, pq, 3, colour, -1, cv2.LINE_AA)
            _skeleton(cv2, image, fitted[p.id][t] * np.array([sx, sy]), parents[p.id], colour, 2)
            top = fitted[p.id][t] * np.array([sx, sy])
            head = top[np.argmin(np.where(np.isfinite(top[:, 1]), top[:, 1], np.inf))]
            label = f"person {p.id}" + ("" if p.seen[t] else " (not seen)")
            if (at := _point(head - [30, 12])) is not None:
                cv2.putText(image, label, at, cv2.FONT_HERSHEY_SIMPLEX, font, colour, 1, cv2.LINE_AA)
            above = view(worlds[p.id][t])
            _skeleton(cv2, side, above, parents[p.id], colour, 2)
            if (at := _point(above[0] + [8, -8])) is not None:
                cv2.putText(side, str(p.id), at, cv2.FONT_HERSHEY_SIMPLEX, font, colour, 1, cv2.LINE_AA)
        return side

    frames_in = preview_frames(job, frames)
    written = write_beside_panel(
        frames_in, out, fps=float(people[0].track.fps), name=job.preview, draw=draw, progress=progress
    )
    if written == 0:
        raise MonocapError(f"{job.preview}: no frames to write (the video gave none)")
    return written

"""The renderer: a shaded capsule body on a floor grid, with one flat coloured disc per keypoint, to video.

Conventions: images are OpenCV BGR ``uint8 [height, width, 3]``; marker colours from
`capture.markers.marker_colors` are RGB and converted here. The camera is static, so the background (a neutral
grey with the floor grid, lines every 0.5 m on the floor plane) is drawn once. Each frame the body primitives
(bone capsules, the torso quadrilateral, the head sphere) are drawn far to near (painter's algorithm), shaded by a
fixed light (from the camera's upper left) and darkened with depth; then the markers of the keypoints that no
nearer body part hides, nearest last. Marker radius: 5 px at 480 px image height, scaled with the height.
Video: OpenCV's ``mp4v`` (MPEG-4 Part 2) in an ``.mp4`` file (this OpenCV build has no H.264 encoder).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import bvh
from capture import Camera, JointMap
from capture.markers import marker_colors

from .body import RenderBody, bone_endpoints, render_body
from .errors import SyntheticError
from .noise import torso_occlusion
from .projection import SubjectFrame, keypoint_positions, project_motion, subject_frame

BACKGROUND_BGR = (186, 192, 196)
GRID_BGR = (150, 154, 156)
BODY_RGB = np.array([150.0, 162.0, 190.0])  # grey-blue, low saturation
_LIGHT_CAM = np.array([-0.45, -0.65, -0.6]) / np.linalg.norm([-0.45, -0.65, -0.6])  # towards the light, camera frame
_TRUNK = ("spine", "pelvis", "clavicle", "neck")  # parts that never hide the torso's corner keypoints
_SHIFT = 2  # sub-pixel bits for cv2 drawing
_ONE = 1 << _SHIFT


class Renderer:
    """Renders one motion through one camera (``body_rgb``: the body's colour before shading; default `BODY_RGB`).

    Attributes:
        marker_visible: ``[frames, keypoints]`` True where the keypoint's marker is drawn (mapped, in front of the
            camera, not hidden by a nearer body part).
        keypoints_xy: ``[frames, keypoints, 2]`` the clean projected keypoints (marker centres).
        colors_rgb: ``[keypoints, 3]`` uint8 marker colours.
    """

    def __init__(
        self,
        motion: bvh.Motion,
        camera: Camera,
        joint_map: JointMap,
        *,
        body_width: float = 1.0,
        body_rgb: tuple[float, float, float] | None = None,
    ) -> None:
        if not (np.isfinite(body_width) and 0.2 <= body_width <= 4.0):
            raise SyntheticError(f"body width must be between 0.2 and 4.0 (1.0 = normal), got {body_width!r}")
        self.camera = camera
        self.body_rgb = BODY_RGB if body_rgb is None else np.asarray(body_rgb, dtype=np.float64)  # before shading
        self.layout = joint_map.layout
        points = keypoint_positions(motion, joint_map)
        self.frame: SubjectFrame = subject_frame(motion, joint_map, points)
        self.body: RenderBody = render_body(motion.skeleton, joint_map, self.frame.stature, body_width)
        positions, rotations = motion.world_transforms()
        self.num_frames = motion.num_frames
        self.colors_rgb = marker_colors(self.layout)
        self._colors_bgr = [tuple(int(v) for v in c[::-1]) for c in self.colors_rgb]
        self.keypoints_xy = project_motion(motion, camera, joint_map).xy
        kp_joints = np.full(self.layout.num_keypoints, -1, dtype=np.int64)
        for k, e in joint_map.as_dict().items():
            kp_joints[self.layout.index(k)] = motion.skeleton.index(e.joint)
        self._kp_joints = kp_joints
        self._kz = camera.to_camera(points)[..., 2]
        self._prepare(motion.skeleton, positions, rotations, points)
        self.marker_visible = self._visibility(points)
        self.marker_radius = max(2, round(5 * camera.height / 480))
        self.background = self._background()

    # --- geometry, vectorised over frames ----------------------------------------------------------------------
    def _to_px(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cam = self.camera.to_camera(world)
        z = cam[..., 2]
        return self.camera.project(world), z

    def _prepare(
        self, skeleton: bvh.Skeleton, positions: np.ndarray, rotations: np.ndarray, points: np.ndarray
    ) -> None:
        m, cam = self.body, self.camera
        ends = bone_endpoints(m, skeleton, positions, rotations)  # [F, B, 2, 3]
        self._bone_px, bone_z = self._to_px(ends)  # [F, B, 2, 2], [F, B, 2]
        self._bone_z = bone_z
        zc = np.maximum(bone_z.mean(axis=2), 1e-9)
        self._bone_r_px = cam.fx * m.bone_radius[None, :] / zc  # [F, B]
        axis_cam = cam.to_camera(ends[:, :, 1]) - cam.to_camera(ends[:, :, 0])
        self._bone_shade = _capsule_shade(axis_cam, cam.to_camera(ends.mean(axis=2)))  # [F, B, 2], [F, B, 2]
        self._head = None
        if m.head >= 0:
            centre = bvh.transform_points(positions, rotations, [m.head], m.head_centre_local[None])[:, 0]
            px, z = self._to_px(centre)
            self._head = (px, z, cam.fx * m.head_radius / np.maximum(z, 1e-9), centre)
        self._torso = None
        if m.torso is not None:
            corners = positions[:, list(m.torso)]  # [F, 4, 3]
            px, z = self._to_px(corners)
            cc = cam.to_camera(corners)
            normal = np.cross(cc[:, 2] - cc[:, 0], cc[:, 3] - cc[:, 1])
            normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
            light = np.abs(normal @ _LIGHT_CAM)
            self._torso = (px, z, cam.fx * m.torso_radius / np.maximum(z.mean(axis=1), 1e-9), light)
        zs = [bone_z.reshape(self.num_frames, -1)]
        self._zmin = np.concatenate(zs, axis=1).min(axis=1)
        self._zmax = np.concatenate(zs, axis=1).max(axis=1)

    def _visibility(self, points: np.ndarray) -> np.ndarray:
        """Marker visibility ``[frames, keypoints]``: not behind the torso, not inside a nearer capsule's outline,
        face points turned toward the camera."""
        m, cam = self.body, self.camera
        xy = self.keypoints_xy
        pc = cam.to_camera(points)
        z = pc[..., 2]
        present = np.isfinite(xy[..., 0]) & (z > 0)
        stature = self.frame.stature
        from capture import Track2D

        track = Track2D(self.layout, xy, np.where(present, 1.0, np.nan), 30.0, cam.width, cam.height)
        hidden = torso_occlusion(track, z, pc)
        own = _own_bones(self._kp_joints, m)  # [K, B]
        corner = np.array([k.endswith(("_shoulder", "_hip")) for k in self.layout.keypoints])
        trunk = np.array([kind in _TRUNK for kind in m.bone_kind], dtype=bool)
        own |= corner[:, None] & trunk[None, :]
        k_front = z - m.keypoint_radius[None, :]
        for lo in range(0, self.num_frames, 256):  # capsules, in blocks of frames to bound memory
            sl = slice(lo, lo + 256)
            hidden[sl] |= _covered(xy[sl], self._bone_px[sl], self._bone_z[sl], self._bone_r_px[sl], m.bone_radius,
                                   k_front[sl] - 0.01 * stature, own)  # fmt: skip
        with np.errstate(invalid="ignore"):
            if self._head is not None:
                hpx, hz, hr, centre = self._head
                dh = np.linalg.norm(xy - hpx[:, None], axis=-1)
                face = self._kp_joints == m.head
                in_head = (dh < hr[:, None]) & ((hz[:, None] - m.head_radius) < k_front - 0.01 * stature) & ~face
                hidden |= in_head
                outward = points - centre[:, None]
                to_cam = cam.position[None, None] - points
                cosang = np.sum(outward * to_cam, axis=-1) / np.maximum(
                    np.linalg.norm(outward, axis=-1) * np.linalg.norm(to_cam, axis=-1), 1e-12
                )
                hidden |= face[None] & (cosang < -0.15)
        return present & ~hidden

    def _background(self) -> np.ndarray:
        import cv2

        cam, fr = self.camera, self.frame
        img = np.empty((cam.height, cam.width, 3), dtype=np.uint8)
        img[:] = BACKGROUND_BGR
        mpu = fr.metres_per_unit if np.isfinite(fr.metres_per_unit) else 1.75 / max(fr.stature, 1e-9)
        step = 0.5 / mpu
        a = np.eye(3)[int(np.argmin(np.abs(np.eye(3) @ fr.up)))]
        a -= fr.up * float(a @ fr.up)
        a /= np.linalg.norm(a)
        b = np.cross(fr.up, a)
        origin = fr.centre - fr.up * float(fr.centre @ fr.up - fr.floor)
        reach = max(np.linalg.norm(cam.position - origin) * 2.0, 8.0 / mpu)
        n = min(int(np.ceil(reach / step)), 200)
        s = np.linspace(-n * step, n * step, 4 * n + 1)
        near = 0.02 * fr.stature
        for u, v in ((a, b), (b, a)):
            for k in range(-n, n + 1):
                line = origin[None] + u[None] * (k * step) + v[None] * s[:, None]
                cz = cam.to_camera(line)[:, 2]
                px = cam.project(line)
                ok = cz > near
                for run in _runs(ok):
                    seg = np.round(px[run] * _ONE).astype(np.int64)
                    if len(seg) >= 2 and np.all(np.abs(seg) < 2**28):
                        cv2.polylines(img, [seg.reshape(-1, 1, 2)], False, GRID_BGR, 1, cv2.LINE_AA, _SHIFT)
        return img

    # --- drawing -----------------------------------------------------------------------------------------------
    def _draw_lists(self) -> None:
        """Everything `render` draws, as plain ints per frame (fixed point, ``_SHIFT`` bits), computed at once."""
        n, lim = self.num_frames, 2**28
        bz = self._bone_z.mean(axis=2)  # [F, B]
        span = np.maximum(self._zmax - self._zmin, 1e-9)[:, None]

        def fade(z: np.ndarray) -> np.ndarray:
            return 1.0 - 0.35 * np.clip((z - self._zmin[:, None]) / span, 0.0, 1.0)

        def bgr(shade: np.ndarray) -> np.ndarray:
            return np.clip(shade[..., None] * self.body_rgb, 0, 255).astype(np.int64)[..., ::-1]

        def fixed(px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ok = np.all(np.isfinite(px), axis=-1) & np.all(np.abs(np.nan_to_num(px)) * _ONE < lim, axis=-1)
            return np.round(np.nan_to_num(px) * _ONE).astype(np.int64), ok

        ends, ok = fixed(self._bone_px)  # [F, B, 2, 2]
        r = np.nan_to_num(self._bone_r_px)
        ok = np.all(ok, axis=-1) & np.all(self._bone_z > 0, axis=-1) & np.isfinite(self._bone_r_px)
        thick = np.maximum(1, np.round(2 * r)).astype(np.int64)
        off = np.round(-0.2 * r * _ONE).astype(np.int64)
        f = fade(bz)
        dark, light = bgr(self._bone_shade[..., 0] * f), bgr(self._bone_shade[..., 1] * f)
        hi = ends + off[..., None, None]
        depth = [np.where(ok, bz, -np.inf)]
        extra: list[list[tuple]] = [[] for _ in range(n)]
        if self._torso is not None:
            px, z, tr, lit = self._torso
            quad, qok = fixed(px)
            tz = z.mean(axis=1)
            tok = np.all(qok, axis=1) & np.all(z > 0, axis=1)
            colour = bgr((0.45 + 0.5 * lit)[:, None] * fade(tz[:, None]))[:, 0]
            t_thick = np.maximum(1, (2 * np.nan_to_num(tr)).astype(np.int64))
            for i in range(n):
                extra[i].append(("torso", quad[i].astype(np.int32), tuple(colour[i].tolist()), int(t_thick[i])))
            depth.append(np.where(tok, tz, -np.inf)[:, None])
        if self._head is not None:
            hpx, hz, hr, _ = self._head
            c, hok = fixed(hpx)
            c2, _ = fixed(hpx - 0.25 * hr[:, None])
            rr = np.round(np.nan_to_num(hr) * _ONE).astype(np.int64)
            fz = fade(hz[:, None])[:, 0]
            base, shine = bgr(0.55 * fz), bgr(0.8 * fz)
            for i in range(n):
                extra[i].append(
                    ("head", tuple(c[i].tolist()), int(rr[i]), tuple(base[i].tolist()), tuple(c2[i].tolist()),
                     int(0.6 * rr[i]), tuple(shine[i].tolist()))
                )  # fmt: skip
            depth.append(np.where(hok & (hz > 0), hz, -np.inf)[:, None])
        all_depth = np.concatenate(depth, axis=1)
        order = np.argsort(-all_depth, axis=1, kind="stable")
        count = np.sum(np.isfinite(all_depth), axis=1)
        bones = len(self.body.bone_radius)
        self._draw: list[list[tuple]] = []
        self._draw_depth: list[list[float]] = []  # the depth of each item of `_draw` (far to near)
        for i in range(n):
            items: list[tuple] = []
            depths: list[float] = []
            e, h, t, d, li = ends[i].tolist(), hi[i].tolist(), thick[i].tolist(), dark[i].tolist(), light[i].tolist()
            for k in order[i, : count[i]].tolist():
                if k < bones:
                    items.append(("bone", tuple(e[k][0]), tuple(e[k][1]), tuple(d[k]), t[k]))
                    depths.append(float(all_depth[i, k]))
                    if t[k] >= 4:
                        items.append(("bone", tuple(h[k][0]), tuple(h[k][1]), tuple(li[k]), max(1, t[k] // 2)))
                        depths.append(float(all_depth[i, k]))
                else:
                    items.append(extra[i][k - bones])
                    depths.append(float(all_depth[i, k]))
            self._draw.append(items)
            self._draw_depth.append(depths)
        kz = np.where(self.marker_visible, self._kz, -np.inf)
        korder = np.argsort(-kz, axis=1, kind="stable")
        centres = np.round(np.nan_to_num(self.keypoints_xy) - 0.5).astype(np.int64)
        self._markers = [
            [
                (tuple(centres[i, k].tolist()), self._colors_bgr[k])
                for k in korder[i].tolist()
                if self.marker_visible[i, k]
            ]
            for i in range(n)
        ]

    def render(self, i: int) -> np.ndarray:
        """Frame ``i`` as a BGR image ``[height, width, 3]`` uint8."""
        import cv2

        if not hasattr(self, "_draw"):
            self._draw_lists()
        img = self.background.copy()
        draw_items(img, self._draw[i])
        radius = self.marker_radius
        for centre, colour in self._markers[i]:
            cv2.circle(img, centre, radius, colour, -1, cv2.LINE_8)
        return img

    def draw_list(self, i: int) -> tuple[list[tuple], list[float]]:
        """Frame ``i``'s body primitives, far to near, and the depth of each (camera z, file units), for drawing
        several bodies into one image (`synthetic.render_people`)."""
        if not hasattr(self, "_draw"):
            self._draw_lists()
        return self._draw[i], self._draw_depth[i]

    def write_video(self, path: str, fps: float, progress: Callable[[int], None] | None = None) -> None:
        """Write every frame to ``path`` (mp4v). SyntheticError when OpenCV cannot open the writer."""
        write_frames(path, fps, (self.camera.width, self.camera.height), self.num_frames, self.render, progress)


def write_frames(
    path: str,
    fps: float,
    size: tuple[int, int],
    num_frames: int,
    render: Callable[[int], np.ndarray],
    progress: Callable[[int], None] | None = None,
) -> None:
    """Write ``render(i)`` (BGR ``[height, width, 3]`` uint8, ``size`` = ``(width, height)``) for every frame ``i``
    to the mp4v video ``path``; ``progress`` is called with 1 after each. SyntheticError when OpenCV cannot open the
    writer."""
    import cv2

    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not writer.isOpened():
        raise SyntheticError(f"{path}: OpenCV cannot write an mp4v video here; use --no-video")
    try:
        for i in range(num_frames):
            writer.write(render(i))
            if progress is not None:
                progress(1)
    finally:
        writer.release()


def draw_items(img: np.ndarray, items: list[tuple]) -> None:
    """Draw body primitives (`Renderer.draw_list`) into ``img`` in the order given."""
    import cv2

    aa = cv2.LINE_AA
    for item in items:
        kind = item[0]
        if kind == "bone":
            cv2.line(img, item[1], item[2], item[3], item[4], aa, _SHIFT)
        elif kind == "torso":
            _, quad, colour, thick = item
            cv2.fillConvexPoly(img, quad, colour, aa, _SHIFT)
            cv2.polylines(img, [quad.reshape(-1, 1, 2)], True, colour, thick, aa, _SHIFT)
        else:
            _, c, rr, base, c2, rr2, shine = item
            cv2.circle(img, c, rr, base, -1, aa, _SHIFT)
            cv2.circle(img, c2, rr2, shine, -1, aa, _SHIFT)


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    idx = np.nonzero(mask)[0]
    if idx.size == 0:
        return []
    cuts = np.nonzero(np.diff(idx) > 1)[0] + 1
    return np.split(idx, cuts)


def _capsule_shade(axis_cam: np.ndarray, centre_cam: np.ndarray) -> np.ndarray:
    """Brightness of a capsule's rim and of its lit ridge ``[..., 2]`` (0-1) under the fixed light."""
    axis = axis_cam / np.maximum(np.linalg.norm(axis_cam, axis=-1, keepdims=True), 1e-12)
    view = -centre_cam / np.maximum(np.linalg.norm(centre_cam, axis=-1, keepdims=True), 1e-12)
    light = np.broadcast_to(_LIGHT_CAM, axis.shape)
    lit = light - axis * np.sum(light * axis, axis=-1, keepdims=True)  # the best-lit surface normal direction
    lit_n = np.linalg.norm(lit, axis=-1)
    facing = view - axis * np.sum(view * axis, axis=-1, keepdims=True)
    facing /= np.maximum(np.linalg.norm(facing, axis=-1, keepdims=True), 1e-12)
    front = np.clip(np.sum(facing * light, axis=-1), 0.0, 1.0)
    return np.stack([0.35 + 0.35 * front, 0.45 + 0.5 * np.clip(lit_n, 0.0, 1.0)], axis=-1)


def _covered(
    xy: np.ndarray,
    bone_px: np.ndarray,
    bone_z: np.ndarray,
    bone_r_px: np.ndarray,
    bone_radius: np.ndarray,
    k_front: np.ndarray,
    own: np.ndarray,
) -> np.ndarray:
    """``[frames, keypoints]`` True where a keypoint's pixel is inside a projected capsule ``[frames, bones]``
    whose front surface is nearer than the keypoint's (``k_front``), ignoring the keypoint's ``own`` bones."""
    a, b = bone_px[:, None, :, 0], bone_px[:, None, :, 1]  # [F, 1, B, 2]
    p = xy[:, :, None, :]
    ab = b - a
    with np.errstate(invalid="ignore"):
        t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-9), 0.0, 1.0)
        d = np.linalg.norm(a + t[..., None] * ab - p, axis=-1)  # [F, K, B]
        front = bone_z[:, None, :, 0] * (1 - t) + bone_z[:, None, :, 1] * t - bone_radius[None, None, :]
        covered = (d < bone_r_px[:, None, :]) & (front < k_front[..., None]) & ~own[None]
    return np.any(covered, axis=-1)


def _own_bones(joint_of: np.ndarray, body: RenderBody) -> np.ndarray:
    """``[keypoints, bones]`` True for the bones that touch a keypoint's own joint (they never hide it)."""
    j = np.asarray(joint_of)[:, None]
    return (body.bone_joints[None, :, 0] == j) | (body.bone_joints[None, :, 1] == j)

"""`monocap eval RESULT.bvh TRUTH.bvh [--camera camera.json --keypoints K.csv] [--joints A,B] [--map M] [--json]`.

Accuracy of a result against the truth (see `synthetic.metrics` for the definitions): MPJPE, PA-MPJPE, per-joint errors,
acceleration error and each motion's own mean acceleration, jitter and foot sliding as WHAM and GVHMR define them (mean
jerk in 10 m/s^3; mm per frame where the truth's feet move under 1 cm), in millimetres when the files' units can be
guessed. Points compared: the joints when both skeletons have the same joint names; the pairs of a ``--map`` TOML file
(``"ResultJoint" = "TruthJoint"``); else the keypoints both skeletons observe by name rules. With a camera and a
keypoint file, the 2D reprojection RMSE (pixels) of the result's keypoints, found by name rules on the result's skeleton
for the keypoint file's layout; the result must then be in the camera's world frame and units (as `monocap fit --camera`
writes it), and the camera of the keypoints' image size (a camera of another size with the same aspect ratio is
rescaled, as `monocap fit` does; another aspect ratio is an error). ``--joints`` takes the names of the points compared,
or anatomical names (``LeftKnee``, ``right_elbow``) as `monocap plot` does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import typer

import bvh
from capture import Camera
from synthetic.metrics import reprojection_rmse
from synthetic.motion_comparison import compare_motions, rules_joint_map
from synthetic.projection import keypoint_positions

from ..angles import anatomical_keypoint, resolve_joint
from ..errors import MonocapError
from ..summaries import plural


def reprojection(result: bvh.Motion, camera: Camera, keypoints: str | Path) -> dict[str, Any]:
    """Reprojection RMSE (px) of ``result``'s keypoints against a keypoint file, with what it was computed on."""
    from capture.keypoint_files import read_keypoints, sidecar_path

    options: dict[str, Any] = {}
    if not sidecar_path(keypoints).exists():  # no sidecar: the camera's image size and the result's frame rate
        options = {"fps": result.fps, "width": camera.width, "height": camera.height}
    track = read_keypoints(keypoints, **options)
    notes = []
    if (camera.width, camera.height) != (track.width, track.height):
        if abs(camera.width / camera.height - track.width / track.height) > 0.01:
            raise MonocapError(
                f"the camera is {camera.width}x{camera.height} but the keypoints of {keypoints} are {track.width}x"
                f"{track.height} (another aspect ratio); give the camera the keypoints were seen with"
            )
        notes.append(
            f"the camera is {camera.width}x{camera.height}, the keypoints {track.width}x{track.height}: the camera "
            "was rescaled to the keypoints' size (same field of view)"
        )
        camera = camera.with_image_size(track.width, track.height)
    frames = min(track.num_frames, result.num_frames)
    if track.num_frames != result.num_frames:
        notes.append(
            f"frame counts differ (result {result.num_frames}, keypoints {track.num_frames}); "
            f"reprojected the first {frames}"
        )
    jmap = rules_joint_map(result, track.layout)
    points = keypoint_positions(result.slice(0, frames), jmap)
    valid = track.valid[:frames]
    rmse = reprojection_rmse(points, camera, track.xy[:frames], valid)
    used = int((valid & np.all(np.isfinite(points), axis=-1)).sum())
    return {"reprojection_rmse_px": rmse, "layout": track.layout.name, "keypoints_used": used, "notes": notes}


def read_joint_pairs(path: str | Path) -> dict[str, str]:
    """A ``--map`` TOML file of ``"ResultJoint" = "TruthJoint"`` lines (result joint -> truth joint)."""
    import tomllib

    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise MonocapError(f"{path}: no such joint map file") from None
    except tomllib.TOMLDecodeError as err:
        raise MonocapError(f"{path}: not valid TOML ({err})") from None
    bad = [k for k, v in data.items() if not isinstance(v, str)]
    if bad or not data:
        raise MonocapError(
            f"{path}: expected lines 'ResultJoint = \"TruthJoint\"'"
            + (f"; not a joint name for {', '.join(bad)}" if bad else "; the file maps nothing")
        )
    return dict(data)


def resolve_points(
    names: Sequence[str], result: bvh.Motion, truth: bvh.Motion, pairs: dict[str, str] | None
) -> list[str]:
    """``--joints`` as the names `synthetic.compare_motions` compares: when joints are compared (same joint names, or
    a ``--map``), a result joint name or an anatomical name found on the result's skeleton (``LeftKnee`` ->
    ``LeftLeg`` on a CMU-style one, as `monocap plot` reads it); when keypoints are compared (other skeletons), a
    keypoint name, anatomical names in any spelling (``LeftKnee`` -> ``left_knee``). Anything else is passed on
    unchanged (the comparison then names the valid points)."""
    by_joints = pairs is not None or set(result.skeleton.names) == set(truth.skeleton.names)
    out = []
    for name in names:
        if not by_joints:
            out.append(anatomical_keypoint(name) or name)
            continue
        try:
            out.append(resolve_joint(result, name))
        except MonocapError:
            out.append(name)
    return out


def evaluate(
    result_path: str | Path,
    truth_path: str | Path,
    *,
    camera_path: str | Path | None = None,
    keypoints_path: str | Path | None = None,
    joints: Sequence[str] | None = None,
    map_path: str | Path | None = None,
) -> dict[str, Any]:
    """Everything `monocap eval` reports, JSON-ready (NaN as None)."""
    if (camera_path is None) != (keypoints_path is None):
        raise MonocapError("the reprojection error needs both --camera camera.json and --keypoints K.csv")
    result, truth = bvh.load(result_path), bvh.load(truth_path)
    pairs = read_joint_pairs(map_path) if map_path is not None else None
    if joints is not None:
        joints = resolve_points(joints, result, truth, pairs)
    comparison = compare_motions(result, truth, joints=joints, joint_map=pairs)
    report: dict[str, Any] = {"result": str(result_path), "truth": str(truth_path), **comparison.to_dict()}
    report["reprojection_rmse_px"] = None
    if camera_path is not None and keypoints_path is not None:
        rep = reprojection(result, Camera.load(camera_path), keypoints_path)
        value = rep.pop("reprojection_rmse_px")
        report["reprojection_rmse_px"] = value if math.isfinite(value) else None
        report["notes"] = report["notes"] + rep.pop("notes")
        report["reprojection"] = rep
    return report


def _num(value: float | None, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def format_report(report: dict[str, Any]) -> list[str]:
    """The human-readable table of `evaluate`'s report, one string per line."""
    u = report["units"]
    lines = [
        f"{report['result']} vs {report['truth']}",
        f"  compared: {plural(report['frames'], 'frame')}, {plural(len(report['joints']), 'point')} "
        f"({report['method']})",
        f"  MPJPE              {_num(report['mpjpe']):>10} {u}",
        f"  PA-MPJPE           {_num(report['pa_mpjpe']):>10} {u}",
        f"  acceleration error {_num(report['accel_error'], 3):>10} {u}/frame^2",
        f"  mean acceleration  {_num(report['result_accel'], 3):>10} {u}/frame^2 (truth "
        f"{_num(report['truth_accel'], 3)})",
    ]
    if report.get("jitter") is not None:
        lines.append(
            f"  jitter             {_num(report['jitter']):>10} x 10 m/s^3 (truth {_num(report['truth_jitter'])}; "
            "WHAM's and GVHMR's: mean jerk)"
        )
    if report.get("foot_slide") is not None:
        lines.append(
            f"  foot slide         {_num(report['foot_slide']):>10} {u}/frame where the truth's feet stand (truth "
            f"{_num(report['truth_foot_slide'])})"
        )
    if report.get("reprojection"):
        rep = report["reprojection"]
        lines.append(
            f"  reprojection RMSE  {_num(report['reprojection_rmse_px']):>10} px "
            f"({rep['keypoints_used']} {rep['layout']} keypoints)"
        )
    width = max(len("point"), *(len(k) for k in report["per_joint"]))
    lines.append(f"  {'point':<{width}}  error ({u})")
    lines += [f"  {k:<{width}}  {_num(v):>10}" for k, v in report["per_joint"].items()]
    return lines


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_(
        result: Path = typer.Argument(..., metavar="RESULT.bvh", help="The BVH to evaluate."),
        truth: Path = typer.Argument(..., metavar="TRUTH.bvh", help="The ground-truth BVH."),
        camera: Path | None = typer.Option(None, "--camera", help="camera.json (with --keypoints: reprojection)."),
        keypoints: Path | None = typer.Option(None, "--keypoints", help="Keypoint file (with --camera)."),
        joints: str | None = typer.Option(
            None, "--joints", help="Comma-separated points to compare (names, or LeftKnee-style as in plot)."
        ),
        map_file: Path | None = typer.Option(None, "--map", help='TOML of ResultJoint = "TruthJoint" pairs.'),
        as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    ) -> None:
        """Accuracy of a BVH against the truth: MPJPE, PA-MPJPE, per-joint errors, jitter, foot slide, reprojection."""
        names = [j.strip() for j in joints.split(",") if j.strip()] if joints else None
        report = evaluate(result, truth, camera_path=camera, keypoints_path=keypoints, joints=names, map_path=map_file)
        for note in report["notes"]:
            typer.echo(f"monocap: note: {note}", err=True)
        if as_json:
            typer.echo(json.dumps(report, indent=2))
        else:
            for line in format_report(report):
                typer.echo(line)

"""`monocap synth [FILE.bvh | --motion NAME] -o DIR`: a synthetic capture folder from a known motion."""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path
from typing import Any

import typer

import bvh

from ..errors import MonocapError
from ..options import force_option, parse_size
from ..outputs import check_output_folder
from ..progress import progress_bar
from ..summaries import plural


def output_folder(output: Path | None, alias: Path | None, usage: str) -> Path:
    """The folder of ``-o/--output`` (or its older spelling ``--out``, kept hidden); MonocapError when neither or
    two different folders are given."""
    if output is not None and alias is not None and output != alias:
        raise MonocapError(f"-o {output} and --out {alias} name two folders; give one (-o DIR)")
    folder = output if output is not None else alias
    if folder is None:
        raise MonocapError(f"no output folder: pass -o DIR ({usage})")
    return folder


def horizontal_fov(long_side_fov_deg: float, width: int, height: int) -> float:
    """The horizontal field of view (degrees) of an image ``width`` x ``height`` whose field of view across its long
    side is ``long_side_fov_deg``."""
    if width >= height:
        return long_side_fov_deg
    half = math.atan(math.tan(math.radians(long_side_fov_deg) / 2.0) * width / height)
    return math.degrees(2.0 * half)


def _source_motion(
    file: Path | None,
    motion: str | None,
    fps: float | None,
    frames: int | None,
    duration: float,
    speed: float,
    seed: int,
) -> tuple[bvh.Motion, str]:
    import synthetic

    if file is not None and motion is not None:
        raise MonocapError("give either a BVH file or --motion NAME, not both")
    if file is None:
        if motion is None:
            names = ", ".join(synthetic.BUILTIN_MOTIONS)
            raise MonocapError(f"nothing to film: give a BVH file or --motion NAME; built-in motions: {names}")
        rate = 30.0 if fps is None else fps
        length = duration if frames is None else frames / rate
        made = synthetic.builtin_motion(motion, duration=length, fps=rate, speed=speed, seed=seed)
        return (made if frames is None else made.slice(0, frames)), motion
    m = bvh.load(file)
    if fps is not None:
        step = m.fps / fps
        if fps <= 0 or step < 1 - 1e-6 or abs(step - round(step)) > 1e-3:
            raise MonocapError(
                f"--fps {fps:g}: a BVH file's frames are kept, so --fps must divide its rate of {m.fps:.6g} fps "
                f"(valid: {', '.join(f'{m.fps / k:.6g}' for k in range(1, 5))}, ...)"
            )
        m = m.slice(step=round(step))
    if frames is not None:
        m = m.slice(0, frames)
    return m, str(file)


def _film_people(motions: list[bvh.Motion], names: list[str], out: Path, *, scene: str, spacing: float, layout: Any,
                 config: Any, azimuth: float, distance: float | None, camera_height: float | None, fov: float,
                 width: int, height: int, video: bool, body_width: float) -> None:  # fmt: skip
    """`monocap synth` of several people: the scene, its folder, one line for the user."""
    import synthetic
    from synthetic.people import make_people_capture
    from synthetic.people_files import write_people_capture

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", synthetic.SyntheticWarning)
        placement = synthetic.CameraPlacement(azimuth_deg=azimuth, distance=distance, camera_height=camera_height,
                                              fov_deg=fov, width=width, height=height)  # fmt: skip
        capture = make_people_capture(motions, names=names, scene=scene, spacing_m=spacing, layout=layout,
                                      placement=placement, noise=config)  # fmt: skip
    for w in caught:
        print(f"monocap: warning: {w.message}", file=sys.stderr)
    if video:
        with progress_bar("render", motions[0].num_frames) as advance:
            write_people_capture(capture, out, video=True, body_width=body_width, progress=advance)
    else:
        write_people_capture(capture, out, video=False, body_width=body_width)
    cam = capture.camera
    typer.echo(
        f"wrote {out}: {plural(motions[0].num_frames, 'frame')} of {len(names)} people ({', '.join(names)}; scene "
        f"{scene}, {spacing:g} m apart; {layout.name}, {cam.width}x{cam.height}); camera at azimuth {azimuth:g} deg; "
        "person i's truth in truth_<i>.bvh"
    )


def body_proportions(spec: str | None, seed: int) -> object:
    """The `synthetic.Proportions` of ``--proportions`` (None: the motion's own skeleton): ``random`` draws them
    from ``seed`` (a stream of its own, so the noise of a seed is the same with and without), else a JSON file."""
    import numpy as np

    import synthetic

    if spec is None:
        return None
    if spec == "random":
        return synthetic.random_proportions(np.random.default_rng([seed, 25]))
    if not spec.lower().endswith(".json"):
        raise MonocapError(f"--proportions {spec}: expected 'random' or a FILE.json of {{segment: factor}}")
    return synthetic.Proportions.load(spec)


def register(app: typer.Typer) -> None:
    @app.command("synth")
    def synth(
        motion: str | None = typer.Option(
            None,
            "--motion",
            "-m",
            help="A built-in motion (see --list); two or three, A,B[,C], film several people in one scene (--scene).",
        ),
        file: Path | None = typer.Argument(None, metavar="FILE.bvh", help="A BVH file to film (on its own skeleton)."),
        output: Path | None = typer.Option(
            None, "-o", "--output", help="Output folder: new or empty, or with --force one that synth wrote before."
        ),
        out_alias: Path | None = typer.Option(None, "--out", hidden=True),
        list_motions: bool = typer.Option(False, "--list", help="List the built-in motions and exit."),
        noise: float = typer.Option(0.0, "--noise", help="Gaussian pixel noise, std in pixels."),
        dropout: float = typer.Option(0.0, "--dropout", help="Share of keypoints missing (0-1)."),
        outliers: float = typer.Option(0.0, "--outliers", help="Share of keypoints moved to a random place (0-1)."),
        swaps: float = typer.Option(0.0, "--swaps", help="Share of frames with left/right labels swapped (0-1)."),
        limb_swaps: float = typer.Option(0.0, "--limb-swaps", help="Share of frames with one limb swapped (0-1)."),
        no_occlusion: bool = typer.Option(False, "--no-occlusion", help="No low scores behind the torso."),
        drift: float = typer.Option(
            0.0, "--drift", help="Slow, frame-to-frame correlated pixel error (a real detector's), std in pixels."
        ),
        drift_time: float = typer.Option(0.5, "--drift-time", help="How long the drift lingers, seconds."),
        seed: int = typer.Option(0, "--seed", help="Seed of the motion's details and of every noise choice."),
        azimuth: float | None = typer.Option(
            None,
            "--azimuth",
            help="Camera azimuth in degrees (0 = front, 90 = left); default 0, or 30 for several people (a walker "
            "crossing the view is not seen in pure profile).",
        ),
        scene: str = typer.Option(
            "cross",
            "--scene",
            help="Several people: 'cross' (lanes --spacing apart in depth; walkers cross in front of each other "
            "halfway) or 'apart' (side by side, no crossing).",
        ),
        spacing: float = typer.Option(1.5, "--spacing", help="Several people: metres between their lanes or places."),
        distance: float | None = typer.Option(
            None, "--distance", help="Camera distance in metres (default: frame all)."
        ),
        camera_height: float | None = typer.Option(
            None, "--camera-height", help="Camera height above the floor in metres (default: chest height)."
        ),
        fov: float = typer.Option(
            50.0, "--fov", help="Field of view in degrees across the image's long side (as in monocap video and fit)."
        ),
        size: str = typer.Option("1280x720", "--size", help="Image size WIDTHxHEIGHT in pixels."),
        fps: float | None = typer.Option(None, "--fps", help="Frame rate (built-in: default 30; BVH: a divisor)."),
        frames: int | None = typer.Option(None, "--frames", help="Number of frames (default: 4 s or the whole file)."),
        duration: float = typer.Option(4.0, "--duration", help="Seconds of a built-in motion (if no --frames)."),
        speed: float = typer.Option(1.0, "--speed", help="Tempo of a built-in motion (2 = twice as fast)."),
        body_width: float = typer.Option(1.0, "--body-width", help="Body width in the video (1.0 = normal)."),
        layout: str = typer.Option("coco17", "--layout", help="Keypoint layout: coco17, halpe26, blazepose33."),
        proportions: str | None = typer.Option(
            None,
            "--proportions",
            help="Film a person built otherwise: 'random' (every segment within +-15%, left and right alike, from "
            "--seed) or FILE.json (an object of segment -> factor); truth.bvh holds that skeleton.",
        ),
        map_file: Path | None = typer.Option(None, "--map", help="Joint map MAP.toml (default: by joint names)."),
        no_video: bool = typer.Option(False, "--no-video", help="Do not render video.mp4."),
        force: bool = force_option("Replace an earlier synth folder (never a folder holding anything else)."),
    ) -> None:
        """Film a known motion with a virtual camera: keypoints (with noise), video, truth BVH and camera."""
        import synthetic
        from capture import JointMap, get_layout

        if list_motions:
            for name in synthetic.BUILTIN_MOTIONS:
                typer.echo(f"{name:14s} {synthetic.DESCRIPTIONS[name]}")
            return
        out = output_folder(output, out_alias, "monocap synth --motion walk -o DIR")
        from synthetic.people_files import ALL_CAPTURE_FILES

        check_output_folder(
            out,
            ALL_CAPTURE_FILES,
            command="synth",
            marker="capture.json",
            force=force,
            inputs=[("the BVH file", file), ("--map", map_file)],
        )
        if frames is not None and frames < 1:
            raise MonocapError(f"--frames must be at least 1, got {frames}")
        width, height_px = parse_size(size)
        lay = get_layout(layout)
        names = [] if motion is None else [m.strip() for m in motion.split(",") if m.strip()]
        motion = names[0] if len(names) == 1 else motion
        config = synthetic.NoiseConfig(
            pixel_sigma=noise,
            dropout=dropout,
            outliers=outliers,
            swaps=swaps,
            limb_swaps=limb_swaps,
            occlusion=not no_occlusion,
            drift_sigma=drift,
            drift_seconds=drift_time,
            seed=seed,
        )
        if len(names) > 1:
            if file is not None or map_file is not None or proportions is not None:
                raise MonocapError("several people (--motion A,B): built-in motions only, on the default skeleton "
                                   "(no BVH file, no --map, no --proportions)")  # fmt: skip
            made = [_source_motion(None, n, fps, frames, duration, speed, seed + i)[0] for i, n in enumerate(names)]
            _film_people(made, names, out, scene=scene, spacing=spacing, layout=lay, config=config,
                         azimuth=30.0 if azimuth is None else azimuth, distance=distance, camera_height=camera_height,
                         fov=horizontal_fov(fov, width, height_px) if 1.0 <= fov <= 179.0 else fov, width=width,
                         height=height_px, video=not no_video, body_width=body_width)  # fmt: skip
            return
        azimuth = 0.0 if azimuth is None else azimuth
        source, name = _source_motion(file, motion, fps, frames, duration, speed, seed)
        joint_map = None if map_file is None else JointMap.load_toml(map_file, lay)
        body = body_proportions(proportions, seed)
        scale = bvh.guess_units(source).metres_per_unit
        per_metre = 1.0 / scale if math.isfinite(scale) else 1.0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", synthetic.SyntheticWarning)
            capture = synthetic.make_capture(
                source,
                layout=lay,
                joint_map=joint_map,
                placement=synthetic.CameraPlacement(
                    azimuth_deg=azimuth,
                    distance=None if distance is None else distance * per_metre,
                    camera_height=None if camera_height is None else camera_height * per_metre,
                    fov_deg=horizontal_fov(fov, width, height_px) if 1.0 <= fov <= 179.0 else fov,
                    width=width,
                    height=height_px,
                ),
                noise=config,
                name=name,
                proportions=body,
            )
        for w in caught:
            if issubclass(w.category, synthetic.SyntheticWarning):
                print(f"monocap: warning: {w.message}", file=sys.stderr)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if no_video:
            synthetic.write_capture(capture, out, video=False, body_width=body_width)
        else:
            with progress_bar("render", capture.motion.num_frames) as advance:
                synthetic.write_capture(capture, out, video=True, body_width=body_width, progress=advance)
        cam = capture.camera
        frame = synthetic.subject_frame(capture.motion, capture.joint_map, capture.points_world)
        offset = cam.position - frame.centre
        horizontal = float(((offset - frame.up * (offset @ frame.up)) ** 2).sum()) ** 0.5
        seen = synthetic.framing(capture.points_world, cam)
        inside = "every keypoint inside the image" if seen.keypoints_out == 0 else "some keypoints outside the image"
        typer.echo(
            f"wrote {out}: {plural(capture.motion.num_frames, 'frame')} of {name} ({lay.name}, "
            f"{cam.width}x{cam.height}); "
            f"camera {horizontal * (scale if math.isfinite(scale) else 1.0):.3g} "
            f"{'m' if math.isfinite(scale) else 'file units'} from the motion's centre at azimuth {azimuth:g} deg; "
            f"{inside}"
        )

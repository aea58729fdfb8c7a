"""`monocap fit KEYPOINTS -o OUT.bvh`: a keypoint track -> BVH on the target skeleton + ``OUT.fit.json``."""

from __future__ import annotations

from pathlib import Path

import typer

from .. import options as opt
from ..errors import MonocapError
from ..outputs import check_outputs
from ..pipeline import FitSetup, fit_outputs, fit_report, fit_sidecar_path, fit_track, summary, write_fit
from ..progress import progress_bar


def register(app: typer.Typer) -> None:
    @app.command("fit")
    def fit(
        keypoints: Path = typer.Argument(
            ..., metavar="KEYPOINTS", help="Keypoint file: long or wide CSV, or an OpenPose JSON folder."
        ),
        output: Path = typer.Option(..., "-o", "--output", help="BVH to write (+ OUT.fit.json diagnostics)."),
        skeleton: Path | None = opt.skeleton_option(),
        map_file: Path | None = opt.map_option(),
        camera: Path | None = opt.camera_option(),
        fov: float | None = opt.fov_option(),
        fov_h: float | None = opt.fov_h_option(),
        fov_v: float | None = opt.fov_v_option(),
        focal: float | None = opt.focal_option(),
        focal_35mm: float | None = opt.focal_35mm_option(),
        fps: float | None = typer.Option(None, "--fps", help="Frame rate, when the keypoint file has no sidecar."),
        size: str | None = typer.Option(None, "--size", help="Image size WIDTHxHEIGHT, when there is no sidecar."),
        layout: str | None = typer.Option(None, "--layout", help="Keypoint layout (coco17, halpe26, ...)."),
        height: float | None = opt.height_option(),
        smooth: float = opt.smooth_option(),
        contacts: bool = opt.contacts_option(),
        force: bool = opt.force_option(),
    ) -> None:
        """Fit the target skeleton's motion to 2D keypoints and write it as BVH with a .fit.json sidecar."""
        from capture import read_keypoints, sidecar_path

        setup = FitSetup(
            skeleton=skeleton,
            joint_map=map_file,
            camera=camera,
            fov_deg=fov,
            focal_px=focal,
            height_m=height,
            smooth=smooth,
            contacts=contacts,
            fov_h_deg=fov_h,
            fov_v_deg=fov_v,
            focal_35mm=focal_35mm,
        )
        setup.check()
        if output.suffix.lower() != ".bvh":
            raise MonocapError(f"{output}: the output must be a .bvh file")
        width, height_px = opt.parse_size(size)
        inputs = [("the keypoint file", keypoints), ("the keypoint file's sidecar", sidecar_path(keypoints))]
        check_outputs(fit_outputs(output), [*inputs, *setup.inputs()], force=force)
        track = read_keypoints(keypoints, fps=fps, width=width, height=height_px, layout=layout)
        with progress_bar("fit", track.num_frames) as advance:
            result = fit_track(track, setup, advance, source=str(keypoints))
        options = {**setup.to_json(), "fps": fps, "size": size, "layout": layout}
        report = fit_report(
            result,
            track,
            setup,
            command="fit",
            inputs={"keypoints": str(keypoints)},
            options=options,
            outputs=[str(output), str(fit_sidecar_path(output))],
        )
        written = write_fit(result, output, report)
        typer.echo(summary(result, written))

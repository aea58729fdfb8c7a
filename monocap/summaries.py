"""The one-line summaries the commands print: a fit's (`summary`), a detection's (`detection_summary`), and
`plural` for the counts in them and in other messages."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def plural(n: int, noun: str) -> str:
    """``1 frame``, ``2 frames``, ``0 frames``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def summary(result: Any, outputs: list[Path]) -> str:
    """One line: frames, reprojection RMSE, focal length, flagged share, planted share, outputs."""
    d = result.diagnostics
    how = "estimated" if d.focal_estimated else "given"
    if d.focal_typical:
        how = "a typical camera's: the keypoints did not fix it; pass --fov or --focal"
    planted = np.any(list(d.planted.values()), axis=0) if d.planted else np.zeros(1, dtype=bool)
    return (
        f"{plural(result.motion.num_frames, 'frame')} fitted: reprojection RMSE {d.rmse_px:.2f} px, focal "
        f"{d.focal_px:.1f} px ({how}), {100 * d.flagged_share:.1f}% of frames flagged, a foot planted in "
        f"{100 * planted.mean():.0f}%; wrote {', '.join(str(p) for p in outputs)}"
    )


def detection_summary(report: Any, choice: Any = None) -> str:
    """One line about a `capture.DetectReport`: frames with the subject, how it was chosen, the model (and why,
    when ``--model auto`` chose it: ``choice`` is the `model_choice.ModelChoice`)."""
    text = f"{report.found} of {plural(report.frames, 'frame')} with the subject ({report.person})"
    if report.missing:
        text += f"; not found in {len(report.missing)}"
    if report.skipped:
        text += f"; {plural(len(report.skipped), 'frame')} failed to decode and were skipped"
    if choice is not None and choice.why:
        return f"{text}; --model auto chose {choice.spec} ({choice.why})"
    return f"{text}; model {report.model}"

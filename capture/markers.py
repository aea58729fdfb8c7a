"""Marker colours of synthetic renders: one distinct, saturated colour per keypoint.

The renderer (`synthetic`) paints each keypoint as a small flat disc of its colour; the built-in colour-marker
detector (`capture.models`, ``--model markers``) finds them. Colours are RGB uint8. They are far from the body's
grey-blue shading and the floor, and from one another in hue and brightness, so that they survive video
compression (H.264 halves the chroma resolution).
"""

from __future__ import annotations

import colorsys

import numpy as np

from .layouts import Layout


def marker_colors(layout: Layout) -> np.ndarray:
    """One RGB colour per keypoint of ``layout`` ``[keypoints, 3]`` uint8, the same for every call."""
    n = layout.num_keypoints
    colours = []
    for i in range(n):
        hue = (i * 0.618033988749895) % 1.0  # golden-ratio steps: neighbours in the list are far apart in hue
        value = 1.0 if i % 2 == 0 else 0.75
        r, g, b = colorsys.hsv_to_rgb(hue, 1.0, value)
        colours.append((round(255 * r), round(255 * g), round(255 * b)))
    return np.array(colours, dtype=np.uint8)

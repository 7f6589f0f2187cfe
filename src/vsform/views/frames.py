"""What an animated view shows of a run: which output samples become frames, and the outline of the
virtual structure. The animation (:mod:`vsform.views.animate`) and the report (:mod:`vsform.views.report`)
both use these.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def even_frames(n_t: int, max_frames: int) -> np.ndarray:
    """Indices of at most ``max_frames`` (at least one) output samples of ``n_t``, evenly spread, first
    and last included: every sample when there are no more than ``max_frames``."""
    if n_t <= 0:
        return np.zeros(0, dtype=np.int64)
    if n_t <= max_frames:
        return np.arange(n_t, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n_t - 1, max(1, max_frames))).astype(np.int64))


def frame_indices(t: np.ndarray, max_frames: int, keep_times: Iterable[float] = ()) -> np.ndarray:
    """Sample indices of the animation frames: about ``max_frames`` evenly spaced in time
    (:func:`even_frames`), always the first and the last, plus, for each time in ``keep_times``
    (perturbations), the sample just before it and the first sample at or after it. Sorted, unique."""
    t = np.asarray(t, dtype=float)
    n = t.size
    base = even_frames(n, max_frames)
    extra = []
    for tp in keep_times:
        k = int(np.searchsorted(t, tp, side="left"))
        extra += [k - 1, k]
    idx = np.concatenate([base, np.asarray(extra, dtype=np.int64)])
    return np.unique(idx[(idx >= 0) & (idx < n)])


def structure_outline(places: np.ndarray) -> list[int]:
    """Robot indices (0-based) along the outline of the virtual structure: the convex hull of the places
    (counter-clockwise), or, for collinear places, the two extreme robots; [] for a single robot."""
    pts = np.asarray(places, dtype=float)
    n = len(pts)
    if n < 2:
        return []
    centred = pts - pts.mean(axis=0)
    if n >= 3:
        try:
            return [int(i) for i in ConvexHull(pts).vertices]
        except (QhullError, ValueError):
            pass
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    along = centred @ vt[0]
    return [int(np.argmin(along)), int(np.argmax(along))]


def outline_ring(points: np.ndarray) -> np.ndarray:
    """The outline of :func:`structure_outline` as a closed polygon through ``points`` (N, 2): (M + 1, 2),
    the first point repeated at the end. Fewer than three points are joined in their order."""
    pts = np.asarray(points, dtype=float)
    ring = structure_outline(pts) if len(pts) >= 3 else list(range(len(pts)))
    return pts[[*ring, *ring[:1]]]

"""Milliseconds per frame of ``vsform animate``: the old renderer (a full figure redraw per frame and a
median-cut palette per GIF frame, taken from git) against the current one, on the same run, in the same
process, one after the other.

    python benchmarks/bench_animate.py                 # the paper's kinematic connected case, 200 frames
    python benchmarks/bench_animate.py --frames 100 --repeat 3 --json

The old implementation is not kept in the package: it is read with ``git show REV:src/vsform/views/animate.py``
(``--old-rev``, default the last commit that had it) into a temporary module; its one import of a name
that no longer exists (``vsform.views.plot._color``) is pointed at ``vsform.views.style.robot_color``, so
both draw the robots in the same colours; for the comparison of pixels the colours that changed on
purpose are aligned too (:data:`ALIGN`). Each format is timed end to end (figure set-up, drawing, encoding,
writing the file), best of ``--repeat``; the pixels of a few frames of both renderers are compared too.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OLD_REV = "1390614b86c9b7aaed2f14a54ce45001daedffae"
"""The last commit with the renderer that redrew the whole figure for every frame."""


ALIGN = (
    # the colours that changed on purpose (one palette for every view), so that a comparison of pixels
    # sees the renderers' differences only
    ('facecolor="tab:blue", alpha=0.08,\n' + " " * 33 + 'edgecolor="tab:blue",',
     "facecolor=_rgba(STRUCTURE_COLOR, 0.08),\n" + " " * 33 + "edgecolor=_rgba(STRUCTURE_COLOR, 0.6),"),
    ('self.ax_i.plot([], [], color="tab:red", lw=1.5)', "self.ax_i.plot([], [], color=INDEX_COLOR, lw=1.5)"),
    ('self.ax_i.plot([], [], "o", color="tab:red", ms=5)', 'self.ax_i.plot([], [], "o", color=CURSOR_COLOR, ms=5)'),
)


def old_module(rev: str = OLD_REV, *, aligned: bool = False) -> ModuleType:
    """The animate module of commit ``rev``, loaded from git as ``vsform_old_animate``; ``aligned``: with
    the colours of :mod:`vsform.views.style` where they changed on purpose (:data:`ALIGN`)."""
    source = subprocess.run(["git", "show", f"{rev}:src/vsform/views/animate.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    shim = "from vsform.views.style import robot_color as _color"
    if aligned:
        for a, b in ALIGN:
            if a not in source:
                raise ValueError(f"{rev}: not the renderer this benchmark knows ({a!r} is missing)")
            source = source.replace(a, b)
        shim += ("\nfrom matplotlib.colors import to_rgba as _rgba"
                 "\nfrom vsform.views.style import CURSOR_COLOR, INDEX_COLOR, STRUCTURE_COLOR")
    source = source.replace("from vsform.views.plot import _color", shim)
    path = Path(tempfile.mkdtemp()) / "vsform_old_animate.py"
    path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("vsform_old_animate", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def paper_run() -> object:
    from vsform.sim.run import simulate
    from vsform.studies.cases import scenario

    return simulate(scenario("kinematic-connected"))


def time_animate(fn, result, path: Path, frames: int, repeat: int) -> float:
    """Best wall time [s] of writing ``path`` with ``fn`` (an ``animate`` function)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(result, path, max_frames=frames)
        best = min(best, time.perf_counter() - t0)
    return best


def compare_frames(old: ModuleType, result, n: int = 5, frames: int = 200) -> dict[str, float]:
    """Pixels of ``n`` frames of both renderers (RGB, before any encoding; ``old`` best loaded with
    ``aligned=True``): the share that differ by more than 48 levels in some channel, and the mean
    absolute difference."""
    from vsform.views import animate as new
    from vsform.views.frames import even_frames

    idx = even_frames(result.n_t, frames)
    trail = max(float(result.t[-1] - result.t[0]) / 10.0, 1e-9)
    a = old._Frames(result, idx, 100, trail)
    b = new._Frames(result, idx, 100, trail)
    picks = set(np.linspace(0, len(idx) - 1, n).round().astype(int).tolist())
    share, mad = [], []
    try:
        for f, fa in enumerate(a):
            if f not in picks:
                continue
            fb = b.draw(f)[..., :3].astype(int)
            d = np.abs(fa.astype(int) - fb)
            share.append(float((d.max(axis=-1) > 48).mean()))
            mad.append(float(d.mean()))
    finally:
        a.close()
        b.close()
    return {"differing_pixels_share_max": max(share), "mean_abs_difference_max": max(mad)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--formats", default="gif,mp4")
    ap.add_argument("--old-rev", default=OLD_REV)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from vsform.views import animate as new

    old = old_module(args.old_rev)
    result = paper_run()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.formats.split(","):
            t_old = time_animate(old.animate, result, Path(tmp) / f"old.{fmt}", args.frames, args.repeat)
            t_new = time_animate(new.animate, result, Path(tmp) / f"new.{fmt}", args.frames, args.repeat)
            n = len(new.even_frames(result.n_t, args.frames))
            rows.append({"format": fmt, "frames": n, "old_ms_per_frame": 1e3 * t_old / n,
                         "new_ms_per_frame": 1e3 * t_new / n, "speedup": t_old / t_new,
                         "old_bytes": (Path(tmp) / f"old.{fmt}").stat().st_size,
                         "new_bytes": (Path(tmp) / f"new.{fmt}").stat().st_size})
    pixels = compare_frames(old_module(args.old_rev, aligned=True), result, frames=args.frames)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    if args.json:
        print(json.dumps({"rows": rows, "pixels": pixels, "load_average_1min": load, "cpus": os.cpu_count()},
                         indent=2))
        return
    print(f"vsform animate, paper's kinematic-connected case ({result.n_t} samples, 3 robots), 960 x 480 px, "
          f"best of {args.repeat}; load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"{'format':<7}{'frames':>7}{'old ms/frame':>14}{'new ms/frame':>14}{'speed-up':>10}"
          f"{'old MB':>9}{'new MB':>9}")
    for r in rows:
        print(f"{r['format']:<7}{r['frames']:>7}{r['old_ms_per_frame']:>14.1f}{r['new_ms_per_frame']:>14.1f}"
              f"{r['speedup']:>9.1f}x{r['old_bytes'] / 1e6:>9.2f}{r['new_bytes'] / 1e6:>9.2f}")
    print(f"frames compared (RGB before encoding): at most {100 * pixels['differing_pixels_share_max']:.2f} % "
          f"of pixels differ by > 48 levels; mean |difference| at most {pixels['mean_abs_difference_max']:.2f}")


if __name__ == "__main__":
    sys.exit(main())

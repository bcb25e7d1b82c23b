"""``score --plot``: the median error against the horizon, one panel per measure, a line per forecaster.

Drawn with OpenCV, which every install has (the video and the map need it), rather than matplotlib,
which would be one more dependency for one picture. Made from the scores' dict alone
(:func:`vidforecast.evaluation.score.score_file`), so a saved ``score --json`` could be drawn alike.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from vidforecast.core.errors import display_path
from vidforecast.evaluation.score import MEASURES, MODELS

PANELS = ("joints_2d_pct_bbox", "pelvis_3d_m", "root_relative_mm")
PANEL_W, PANEL_H = 460, 360
MARGIN_L, MARGIN_R, MARGIN_T, MARGIN_B = 70, 18, 40, 50  # inside a panel: room for the ticks and labels
HEADER_H, LEGEND_H = 58, 44
WHITE, INK, GRID = (255, 255, 255), (40, 40, 40), (225, 225, 225)
COLOURS = {  # BGR; the model strongest, the baselines in colours that differ in grey too
    "2CH-TR": (160, 70, 20),
    "zero-velocity": (120, 120, 120),
    "damped-const-velocity": (0, 130, 230),
    "least-squares-line": (60, 150, 40),
}
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.5, colour=INK, right: bool = False):
    if right:
        (w, _), _ = cv2.getTextSize(text, FONT, scale, 1)
        org = (org[0] - w, org[1])
    cv2.putText(img, text, org, FONT, scale, colour, 1, cv2.LINE_AA)


def nice_ticks(top: float) -> np.ndarray:
    """0 and the round steps (1, 2 or 5 times a power of ten) up to at least ``top``: 4 to 8 of them."""
    top = top if top > 0 else 1.0
    raw = top / 5
    power = 10 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    return np.arange(0, math.ceil(top / step - 1e-9) + 1) * step


def _tick_label(value: float, step: float) -> str:
    digits = max(0, -math.floor(math.log10(step))) if step < 1 else 0
    return f"{value:.{digits}f}"


def _panel(result: dict, key: str) -> np.ndarray:
    """One measure's panel (PANEL_H, PANEL_W, 3): axes, grid, a line with dots per forecaster."""
    img = np.full((PANEL_H, PANEL_W, 3), WHITE, np.uint8)
    horizons = result["horizons_s"]
    series = {m: result["models"][m][key]["median"] for m in MODELS}
    values = [v for s in series.values() for v in s if v is not None]
    ticks = nice_ticks(max(values, default=1.0))
    x0, x1, y0, y1 = MARGIN_L, PANEL_W - MARGIN_R, PANEL_H - MARGIN_B, MARGIN_T
    h_lo, h_hi = 0.0, horizons[-1] + 0.1

    def at(h: float, v: float) -> tuple[int, int]:
        return int(round(x0 + (h - h_lo) / (h_hi - h_lo) * (x1 - x0))), int(round(y0 - v / ticks[-1] * (y0 - y1)))

    step = float(ticks[1] - ticks[0])
    for t in ticks:
        y = at(0, t)[1]
        cv2.line(img, (x0, y), (x1, y), GRID, 1)
        _text(img, _tick_label(float(t), step), (x0 - 8, y + 5), 0.45, right=True)
    for h in horizons:
        x = at(h, 0)[0]
        cv2.line(img, (x, y0), (x, y0 + 5), INK, 1)
        _text(img, f"{h:.1f}", (x - 12, y0 + 22), 0.45)
    cv2.line(img, (x0, y0), (x1, y0), INK, 1)
    cv2.line(img, (x0, y0), (x0, y1), INK, 1)
    _text(img, "seconds ahead", ((x0 + x1) // 2 - 50, PANEL_H - 8), 0.45)
    _text(img, MEASURES[key][0], (x0, 24), 0.55)
    for model in reversed(MODELS):  # the model's line drawn last, on top
        pts = [at(h, v) for h, v in zip(horizons, series[model]) if v is not None]
        thick = 3 if model == MODELS[0] else 2
        for a, b in zip(pts, pts[1:]):
            cv2.line(img, a, b, COLOURS[model], thick, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, thick + 2, COLOURS[model], -1, cv2.LINE_AA)
    return img


def _legend(result: dict, width: int) -> np.ndarray:
    img = np.full((LEGEND_H, width, 3), WHITE, np.uint8)
    x = MARGIN_L
    for model in MODELS:
        label = result.get("forecaster", model) if model == MODELS[0] else model
        cv2.line(img, (x, LEGEND_H // 2), (x + 30, LEGEND_H // 2), COLOURS[model], 3, cv2.LINE_AA)
        cv2.circle(img, (x + 15, LEGEND_H // 2), 5, COLOURS[model], -1, cv2.LINE_AA)
        _text(img, label, (x + 38, LEGEND_H // 2 + 5), 0.5)
        (w, _), _ = cv2.getTextSize(label, FONT, 0.5, 1)
        x += 38 + w + 36
    return img


def score_plot(result: dict) -> np.ndarray:
    """The picture (H, W, 3) uint8 BGR of ``result`` (a :func:`score_file` dict): a header naming the
    file and what was compared, the three panels side by side, the legend under them."""
    panels = np.hstack([_panel(result, key) for key in PANELS])
    width = panels.shape[1]
    header = np.full((HEADER_H, width, 3), WHITE, np.uint8)
    against = f"what {display_path(result['truth'])} observed" if result.get("truth") else "what it observed later"
    counts = ", ".join(str(n) for n in result["compared"])
    _text(header, f"{display_path(result['file'])}: median error of each forecast against {against}", (16, 24), 0.6)
    span = f"{result['horizons_s'][0]:.1f} to {result['horizons_s'][-1]:.1f} s"
    _text(header, f"forecasts compared at {span} ahead: {counts}", (16, 48), 0.5, (90, 90, 90))
    return np.vstack([header, panels, _legend(result, width)])

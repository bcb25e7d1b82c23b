"""The future frames every evaluation reports, shared by the SMPL and the Human3.6M protocols.

Martinez et al. (2017) print ``errors[1, 3, 7, 9, 13, 24]``, i.e. 1-based future frames 2, 4,
8, 10, 14 and 25; the 2CH-TR paper's tables and our SMPL tables use the same columns, so they
are defined once here.
"""

from __future__ import annotations

from vidforecast.core.motion import FPS

HORIZON_FRAMES: tuple[int, ...] = (2, 4, 8, 10, 14, 25)  # 1-based future frames
HORIZON_INDICES: tuple[int, ...] = tuple(f - 1 for f in HORIZON_FRAMES)  # 0-based rows of a forecast
HORIZONS_MS: tuple[int, ...] = tuple(int(round(f * 1000 / FPS)) for f in HORIZON_FRAMES)  # 80 ... 1000

"""Run the CPU estimator on a video and score its per-frame person boxes against MOTChallenge truth.

    .venv/bin/python scripts/score_crowd.py VIDEO [--gt gt.txt] [--every K] [--frames N]
        [--set zoom_tile_frac=0.5 --set motion_proposals=1 ...] [--draw DIR] [--json OUT]

Every K-th frame goes to the estimator (as a video of fps / K, so it tracks across them); each
person's box is the one ``vidforecast estimate`` writes (``blazepose_smpl.boxes_of``). With --gt,
recall and precision by box height (``vidforecast.evaluation.boxes``); without, the people found per
frame and the tracks. ``--set`` overrides an ``EstimatorConfig`` field. --draw writes every 10th
scored frame with the boxes (green: truth to find, grey: ignored truth, red: estimated).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import fields, replace
from pathlib import Path

import cv2
import numpy as np

from vidforecast.core.video import probe, read_frames
from vidforecast.evaluation.boxes import read_mot, score_boxes
from vidforecast.inputs.blazepose import BlazePoseEstimator, EstimatorConfig
from vidforecast.inputs.blazepose_smpl import boxes_of


def config_of(pairs: list[str]) -> EstimatorConfig:
    types = {f.name: f.type for f in fields(EstimatorConfig)}
    changes = {}
    for pair in pairs:
        key, value = pair.split("=", 1)
        kind = types[key]
        changes[key] = bool(int(value)) if kind == "bool" else (int(value) if kind == "int" else float(value))
    return replace(EstimatorConfig(), **changes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("--gt", type=Path)
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--frames", type=int, default=0, help="stop after this many video frames (0: all)")
    ap.add_argument("--start", type=int, default=0, help="first video frame")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--draw", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    info = probe(args.video)
    config = config_of(args.set)
    estimator = BlazePoseEstimator(config)
    truth = read_mot(args.gt) if args.gt else {}
    dets: dict[int, np.ndarray] = {}
    tracks: dict[int, int] = {}
    spent = 0.0
    if args.draw:
        args.draw.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(read_frames(args.video)):
        if args.frames and i >= args.start + args.frames:
            break
        if i < args.start or (i - args.start) % args.every:
            continue
        t0 = time.perf_counter()
        people = estimator(frame, info.fps / args.every)
        spent += time.perf_counter() - t0
        boxes = np.zeros((0, 4))
        if people:
            boxes = boxes_of(np.stack([p.image_px for p in people]), np.stack([p.visibility for p in people]))
        dets[i] = boxes
        for p in people:
            tracks[p.track] = tracks.get(p.track, 0) + 1
        if args.draw and len(dets) % 10 == 1:
            img = frame.copy()
            t = truth.get(i)
            for box, care in zip(t.boxes, t.care) if t else ():
                x, y, w, h = (int(v) for v in box)
                cv2.rectangle(img, (x, y), (x + w, y + h), (0, 200, 0) if care else (160, 160, 160), 1)
            for x, y, w, h in boxes.astype(int):
                cv2.rectangle(img, (x, y), (x + w, y + h), (0, 0, 255), 2)
            cv2.imwrite(str(args.draw / f"{i:05d}.jpg"), img)
    n = len(dets)
    per_frame = [len(b) for b in dets.values()]
    people_frames = sum(per_frame)
    out = {
        "video": str(args.video),
        "set": args.set,
        "frames scored": n,
        "ms/frame": round(1000 * spent / max(n, 1), 1),
        "ms/person-frame": round(1000 * spent / max(people_frames, 1), 1),
        "people/frame mean": round(people_frames / max(n, 1), 2),
        "people/frame max": max(per_frame, default=0),
        "tracks": len(tracks),
        "tracks >= 10 frames": sum(1 for v in tracks.values() if v >= 10),
        "frames with a person": sum(1 for k in per_frame if k),
    }
    if args.gt:
        out.update(score_boxes(truth, dets).row())
    print(json.dumps(out))
    if args.json:
        rows = {int(k): v.round(1).tolist() for k, v in dets.items()}
        args.json.write_text(json.dumps({"summary": out, "boxes": rows}) + "\n")


if __name__ == "__main__":
    main()

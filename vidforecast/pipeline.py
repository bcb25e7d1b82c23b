"""``vidforecast run``: the mission sentence, in order.

read the video -> load its FrankMocap outputs -> track people -> global translation (camera
frame) -> upright world at 25 fps -> 2CH-TR forecast at every video frame -> render the
observed (red) and forecast (green) skeletons over the frames -> annotated video and JSON.

Forecast timing: each track is resampled onto the shared 25 fps grid (multiples of 40 ms).
The forecast shown at video frame f is the one made from the 10 grid samples ending at the
last grid time at or before f's time (up to 40 ms earlier); its 25 frames follow at 40 ms.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from vidforecast import skeleton as smpl
from vidforecast.camera import Intrinsics, project
from vidforecast.forecast import predict
from vidforecast.inputs.frankmocap import find_mocap_dir, load_mocap
from vidforecast.io_utils import ensure_writable_folder
from vidforecast.model import TwoChannelTransformer
from vidforecast.motion import FPS
from vidforecast.outputs.export import PersonForecasts, document, write_document
from vidforecast.tracking import Track, track
from vidforecast.trajectory import camera_to_world, resample_to, trajectory_of, world_to_camera
from vidforecast.video import VideoInfo, probe, read_frames

BATCH = 256
HEAD_JOINT = smpl.JOINT_NAMES.index("head")


@dataclass
class RunOptions:
    """What ``run`` makes. ``every``: draw every k-th observed/forecast frame; ``json_every``: keep
    every k-th forecast in the JSON."""

    out_video: Path | None = None
    json_out: Path | None = None
    mocap_dir: Path | None = None
    focal_px: float | None = None
    weights: Path | None = None
    persons: tuple[int, ...] | None = None
    every: int = 5
    json_every: int = 1
    show_ids: bool = True
    quiet: bool = False


@dataclass
class ClipSummary:
    video: str
    persons: int = 0
    frames_forecast: int = 0
    video_s: float = 0.0
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    stage_s: dict[str, float] = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float:
        return self.video_s / self.wall_s if self.wall_s > 0 else float("inf")


def forecast_track(
    model: TwoChannelTransformer, tr: Track, info: VideoInfo, intr: Intrinsics, focal_known: bool
) -> PersonForecasts | None:
    """All forecasts of one track, in the camera frame; None if it never has 10 frames of history."""
    c = model.config
    traj = trajectory_of(tr, info.fps, intr, focal_known)
    pose_w, trans_w = camera_to_world(traj.pose_aa, traj.translation_m)
    grid = resample_to(pose_w, trans_w, traj.times_s, FPS)
    if len(grid.times_s) < c.n_observed:
        return None
    first_grid = int(round(grid.times_s[0] * FPS))
    frames = np.arange(tr.frames[0], tr.frames[-1] + 1)
    g = np.floor(frames / info.fps * FPS + 1e-6).astype(int) - first_grid
    ok = (g >= c.n_observed - 1) & (g < len(grid.times_s))
    frames, g = frames[ok], g[ok]
    if not len(frames):
        return None
    ends = np.unique(g)
    idx = ends[:, None] - np.arange(c.n_observed - 1, -1, -1)[None, :]
    motion = torch.from_numpy(np.concatenate([grid.pose_aa, grid.translation_m], axis=1)).float()
    observed = motion[torch.from_numpy(idx)]
    missing = torch.from_numpy(~grid.observed[idx])[..., None].expand(-1, -1, 75)
    fut, obs = [], []
    for i in range(0, len(observed), BATCH):
        f, o = predict(model, observed[i : i + BATCH], missing[i : i + BATCH], "model")
        fut.append(f)
        obs.append(o)
    fut_w, obs_w = torch.cat(fut).double().numpy(), torch.cat(obs).double().numpy()
    fut_pose, fut_trans = world_to_camera(fut_w[..., :72].reshape(-1, 72), fut_w[..., 72:].reshape(-1, 3))
    obs_pose, obs_trans = world_to_camera(obs_w[..., :72].reshape(-1, 72), obs_w[..., 72:].reshape(-1, 3))
    joints = smpl.forward_kinematics_np(fut_pose, fut_trans).reshape(len(ends), c.n_future, 24, 3)
    row = np.searchsorted(ends, g)  # the forecast each video frame shows
    end_t = grid.times_s[ends]
    n = len(ends)
    return PersonForecasts(
        person_id=tr.id,
        frames=frames,
        time_s=frames / info.fps,
        observed_pose_aa=obs_pose.reshape(n, c.n_observed, 72)[row],
        observed_translation_m=obs_trans.reshape(n, c.n_observed, 3)[row],
        observed_filled=(~grid.observed[idx])[row],
        forecast_time_s=(end_t[:, None] + np.arange(1, c.n_future + 1) / FPS)[row],
        pose_aa=fut_pose.reshape(n, c.n_future, 72)[row],
        translation_m=fut_trans.reshape(n, c.n_future, 3)[row],
        joints_m=joints[row],
        joints_px=project(joints, intr)[row],
    )


def _observed_joints(p: PersonForecasts, rows: list[int]) -> np.ndarray:
    """(frames, len(rows), 24, 3) camera-frame joints of the observed frames drawn, all at once."""
    n = len(p.frames)
    pose = p.observed_pose_aa[:, rows].reshape(-1, 72)
    trans = p.observed_translation_m[:, rows].reshape(-1, 3)
    return smpl.forward_kinematics_np(pose, trans).reshape(n, len(rows), 24, 3)


def render_video(
    video: Path,
    out: Path,
    info: VideoInfo,
    intr: Intrinsics,
    persons: list[PersonForecasts],
    every: int,
    progress: Progress | None,
    show_ids: bool = True,
) -> None:
    from vidforecast.outputs.overlap import WriteBehind, read_ahead
    from vidforecast.outputs.render import OBSERVED_RGBA, SkeletonRenderer, composite, draw_label, forecast_colours
    from vidforecast.video import VideoWriter

    n_obs, n_fut = persons[0].observed_pose_aa.shape[1] if persons else 10, 25
    fut_rows = list(range(every - 1, n_fut, every)) or [n_fut - 1]
    obs_rows = list(range(n_obs - 1, -1, -every))[::-1]
    colours = forecast_colours(len(fut_rows))
    by_frame = [{int(f): k for k, f in enumerate(p.frames)} for p in persons]
    observed = [_observed_joints(p, obs_rows) for p in persons]
    task = progress.add_task("render", total=info.n_frames) if progress else None
    with (
        SkeletonRenderer(intr, smpl.PARENTS) as renderer,
        VideoWriter(out, info.fps, info.width, info.height) as writer,
    ):
        last_key, overlay = None, None
        with WriteBehind(writer.write) as write:
            for f, frame in enumerate(read_ahead(read_frames(video))):
                shown = [(i, index[f]) for i, index in enumerate(by_frame) if f in index]
                # Video frames between two 25 fps forecast times show the same forecasts: the
                # same drawing (1 frame in 6 at 30 fps, every other one at 50 or 60 fps).
                key = tuple((i, float(persons[i].forecast_time_s[k, 0])) for i, k in shown)
                if key != last_key:
                    skeletons = []
                    for i, k in shown:
                        skeletons += [(j, OBSERVED_RGBA) for j in observed[i][k]]
                        skeletons += [(persons[i].joints_m[k, r], col) for r, col in zip(fut_rows, colours)]
                    overlay = renderer.render_crop(skeletons) if skeletons else None
                    last_key = key
                out_frame = composite(frame, overlay) if overlay is not None else frame
                if show_ids:
                    for i, k in shown:  # above the head of the last observed skeleton
                        head = observed[i][k][-1][HEAD_JOINT] + [0.0, -0.25, 0.0]
                        draw_label(out_frame, f"id {persons[i].person_id}", tuple(project(head, intr)))
                write.put(out_frame)
                if task is not None:
                    progress.advance(task)


def run_clip(
    video: Path, opts: RunOptions, console: Console | None = None, model: TwoChannelTransformer | None = None
) -> ClipSummary:
    """Run every stage on one video; raises :class:`InputError` on bad input (nothing half-written)."""
    from vidforecast.weights import DEFAULT_WEIGHTS, load_model, sha256_of

    console = console or Console(stderr=True)
    start = time.perf_counter()
    summary = ClipSummary(video=str(video))
    stage = lambda name, t0: summary.stage_s.__setitem__(name, round(time.perf_counter() - t0, 3))  # noqa: E731
    for out in (opts.out_video, opts.json_out):  # fail before the work, not after it
        if out is not None:
            ensure_writable_folder(Path(out))
    t0 = time.perf_counter()
    info = probe(video)
    mocap = load_mocap(opts.mocap_dir or find_mocap_dir(Path(video)), info.n_frames)
    summary.notes += [f"skipped {name}: {reason}" for name, reason in mocap.skipped]
    stage("load", t0)
    t0 = time.perf_counter()
    intr = Intrinsics.default(info.width, info.height, opts.focal_px)
    tracks = track(mocap, info.fps)
    if opts.persons is not None:
        tracks = [t for t in tracks if t.id in opts.persons]
    stage("track", t0)
    t0 = time.perf_counter()
    weights = Path(opts.weights) if opts.weights else DEFAULT_WEIGHTS
    model = model or load_model(weights)
    persons = []
    for tr in tracks:
        p = forecast_track(model, tr, info, intr, opts.focal_px is not None)
        if p is None:
            summary.notes.append(f"person {tr.id} skipped: under {model.config.n_observed} frames of history at 25 fps")
        else:
            persons.append(p)
    stage("forecast", t0)
    summary.persons = len(persons)
    summary.frames_forecast = int(sum(len(p.frames) for p in persons))
    summary.video_s = info.n_frames / info.fps
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        disable=opts.quiet,
    ) as progress:
        if opts.out_video is not None:
            t0 = time.perf_counter()
            render_video(Path(video), Path(opts.out_video), info, intr, persons, opts.every, progress, opts.show_ids)
            stage("render", t0)
    if opts.json_out is not None:
        t0 = time.perf_counter()
        doc = document(
            video={
                "path": str(video),
                "fps": info.fps,
                "width": info.width,
                "height": info.height,
                "frames": info.n_frames,
            },
            camera={
                "fx": intr.fx,
                "fy": intr.fy,
                "cx": intr.cx,
                "cy": intr.cy,
                "focal_source": "--focal" if opts.focal_px else "default sqrt(W^2 + H^2)",
            },
            model={"name": "2CH-TR", "weights": str(weights), "sha256": sha256_of(weights)},
            forecast_fps=FPS,
            persons=persons,
            every=opts.json_every,
        )
        write_document(Path(opts.json_out), doc)
        stage("json", t0)
    summary.wall_s = time.perf_counter() - start
    return summary

import os

import numpy as np
import pytest

from vidforecast.core import video
from vidforecast.core.errors import InputError


def _frames(n, w, h):
    """Frames whose content changes: a bright square moving right over a gradient."""
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, :, 0] = np.linspace(0, 200, w, dtype=np.uint8)[None]
        f[:, :, 2] = 60
        x = 2 + 3 * i
        f[h // 4 : h // 2, x : x + 12] = 255
        out.append(f)
    return out


def _leftovers(folder, keep):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def test_roundtrip_h264(tmp_path):
    out = tmp_path / "clip.mp4"
    frames = _frames(12, 64, 48)
    with video.VideoWriter(out, fps=25, width=64, height=48) as w:
        for f in frames:
            w.write(f)
    assert w.encoder in (video.ENCODER_X264, video.ENCODER_MP4V)
    info = video.probe(out)
    assert (info.width, info.height, info.n_frames) == (64, 48, 12)
    assert info.fps == pytest.approx(25.0)
    back = list(video.read_frames(out))
    assert len(back) == 12
    assert back[0].shape == (48, 64, 3) and back[0].dtype == np.uint8
    # lossy, but the content survives: the moving square is where it was written
    for i in (0, 11):
        assert np.abs(back[i].astype(int) - frames[i].astype(int)).mean() < 12
    assert _leftovers(tmp_path, {"clip.mp4"}) == []


def test_h264_is_used_when_imageio_ffmpeg_is_installed():
    pytest.importorskip("imageio_ffmpeg")
    assert video.encoder_available() == video.ENCODER_X264


def test_exception_inside_with_leaves_no_output(tmp_path):
    out = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="boom"), video.VideoWriter(out, fps=30, width=32, height=32) as w:
        w.write(np.zeros((32, 32, 3), np.uint8))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_existing_target_is_kept_when_writing_fails(tmp_path):
    out = tmp_path / "keep.mp4"
    out.write_bytes(b"old")
    with pytest.raises(ValueError), video.VideoWriter(out, fps=30, width=32, height=32) as w:
        w.write(np.zeros((16, 16, 3), np.uint8))  # wrong size
    assert out.read_bytes() == b"old"
    assert _leftovers(tmp_path, {"keep.mp4"}) == []


def test_no_frames_is_an_error_and_leaves_nothing(tmp_path):
    with (
        pytest.raises(ValueError, match="no frames"),
        video.VideoWriter(tmp_path / "empty.mp4", fps=30, width=32, height=32),
    ):
        pass
    assert list(tmp_path.iterdir()) == []


def test_unwritable_folder_is_an_input_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(InputError):
        video.VideoWriter(blocker / "out.mp4", fps=30, width=32, height=32)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root can write to read-only folders")
def test_read_only_folder_is_an_input_error(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(InputError):
            video.VideoWriter(folder / "out.mp4", fps=30, width=32, height=32)
    finally:
        folder.chmod(0o755)


def test_odd_size_is_padded_to_even(tmp_path):
    out = tmp_path / "odd.mp4"
    with video.VideoWriter(out, fps=10, width=33, height=17) as w:
        for _ in range(3):
            w.write(np.full((17, 33, 3), 100, np.uint8))
    info = video.probe(out)
    assert (info.width, info.height) == (34, 18) == (w.out_width, w.out_height)


def test_opencv_fallback_warns_and_writes(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "_ffmpeg_with_x264", lambda: None)
    assert video.encoder_available() == video.ENCODER_MP4V
    out = tmp_path / "fallback.mp4"
    with pytest.warns(RuntimeWarning, match="mp4v"):
        w = video.VideoWriter(out, fps=20, width=64, height=48)
    with w:
        for f in _frames(6, 64, 48):
            w.write(f)
    assert w.encoder == video.ENCODER_MP4V
    info = video.probe(out)
    assert (info.width, info.height, info.n_frames) == (64, 48, 6)
    assert info.fps == pytest.approx(20.0)
    assert _leftovers(tmp_path, {"fallback.mp4"}) == []


def test_probe_missing_and_unreadable(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        video.probe(tmp_path / "nope.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"this is not a video" * 10)
    with pytest.raises(InputError) as err:
        video.probe(junk)
    assert str(junk) in str(err.value)
    with pytest.raises(InputError):
        list(video.read_frames(junk))


def test_probe_rejects_absurd_fps(tmp_path):
    out = tmp_path / "fast.mp4"
    with video.VideoWriter(out, fps=500, width=32, height=32) as w:
        for _ in range(3):
            w.write(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(InputError, match="reports an fps of 500"):
        video.probe(out)


def test_bad_writer_arguments():
    with pytest.raises(ValueError):
        video.VideoWriter("x.mp4", fps=0, width=32, height=32)
    with pytest.raises(ValueError):
        video.VideoWriter("x.mp4", fps=float("nan"), width=32, height=32)
    with pytest.raises(ValueError):
        video.VideoWriter("x.mp4", fps=30, width=0, height=32)


def test_colours_survive_the_yuv420p_pipe(tmp_path):
    """write() converts to yuv420p itself: primaries and greys come back as written."""
    colours = [(0, 0, 255), (0, 255, 0), (255, 0, 0), (128, 128, 128), (30, 200, 90)]  # BGR
    out = tmp_path / "colours.mp4"
    with video.VideoWriter(out, fps=25, width=64, height=48) as w:
        for c in colours:
            for _ in range(3):
                w.write(np.full((48, 64, 3), c, np.uint8))
    back = list(video.read_frames(out))
    for i, c in enumerate(colours):
        mean = back[3 * i + 1][8:-8, 8:-8].reshape(-1, 3).mean(axis=0)
        assert np.abs(mean - c).max() < 8, (c, mean)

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


def _remuxed_at_a_wrong_rate(tmp_path, fps=30, claimed=60, n=24):
    """A clip written at ``fps``, remuxed to Matroska claiming ``claimed`` fps: the frames keep their
    timestamps (``fps`` apart) while the container's rate, and the frame count it makes of its
    duration, say ``claimed``, as a remux that set the wrong rate leaves them."""
    import subprocess

    exe = pytest.importorskip("imageio_ffmpeg").get_ffmpeg_exe()
    src, out = tmp_path / "src.mp4", tmp_path / "wrong_rate.mkv"
    with video.VideoWriter(src, fps=fps, width=64, height=48) as w:
        for f in _frames(n, 64, 48):
            w.write(f)
    subprocess.run([exe, "-y", "-loglevel", "error", "-i", src, "-c", "copy", "-r", str(claimed), out], check=True)
    import cv2

    cap = cv2.VideoCapture(str(out))
    assert cap.get(cv2.CAP_PROP_FPS) == claimed and cap.get(cv2.CAP_PROP_FRAME_COUNT) == n * claimed / fps
    cap.release()
    return out


def test_a_container_rate_its_timestamps_disagree_with_is_not_taken_nor_called_truncation(tmp_path):
    """It was "claims 48 frames but only 24 decode (truncated or damaged?)" and 60 fps: written out at 2x."""
    wrong = _remuxed_at_a_wrong_rate(tmp_path)
    info = video.probe(wrong)
    assert (info.fps, info.container_fps, info.timestamp_fps, info.fps_from) == (30.0, 60.0, 30.0, "timestamps")
    assert info.n_frames == info.container_frames == 24 and info.count_note() is None
    assert info.rate_note() == (
        f"{wrong} claims 60 fps but its frames' timestamps are 33.3 ms apart (30 fps); forecast and written at "
        "30 fps (--fps FPS to choose another)"
    )
    given = video.probe(wrong, fps=60)
    assert (given.fps, given.fps_from, given.n_frames) == (60.0, "--fps", 24)
    assert given.rate_note() == (
        f"{wrong} forecast and written at 60 fps as --fps asks (its container claims 60 fps, its timestamps 30 fps)"
    )
    plain = video.probe(tmp_path / "src.mp4")  # rates that agree: no note
    assert (plain.fps, plain.fps_from, plain.rate_note()) == (30.0, "container", None)


def test_an_absurd_rate_may_be_given_instead(tmp_path):
    out = tmp_path / "fast.mp4"
    with video.VideoWriter(out, fps=500, width=32, height=32) as w:
        for _ in range(3):
            w.write(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(InputError, match=r"reports an fps of 500; .* \(pass --fps FPS, or re-encode it"):
        video.probe(out)
    assert video.probe(out, fps=25).fps == 25.0

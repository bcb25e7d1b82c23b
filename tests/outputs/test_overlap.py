import subprocess
import sys
import threading
import time

import pytest

from vidforecast.outputs.overlap import WriteBehind, read_ahead


def test_read_ahead_keeps_order_and_runs_in_another_thread():
    producers = []

    def items():
        for i in range(50):
            producers.append(threading.current_thread().name)
            yield i

    assert list(read_ahead(items(), depth=3)) == list(range(50))
    assert set(producers) == {"read-ahead"}


def test_read_ahead_raises_the_producers_error():
    def items():
        yield 1
        raise OSError("disk gone")

    got = []
    with pytest.raises(OSError, match="disk gone"):
        for x in read_ahead(items()):
            got.append(x)
    assert got == [1]


def test_read_ahead_stops_its_thread_when_the_consumer_stops_early():
    before = threading.active_count()
    for x in read_ahead(iter(range(10_000)), depth=2):
        if x == 3:
            break
    assert threading.active_count() <= before


def test_write_behind_writes_everything_in_order():
    written = []
    with WriteBehind(written.append, depth=2) as w:
        for i in range(100):
            w.put(i)
    assert written == list(range(100))


def test_write_behind_raises_a_write_error_when_the_block_ends():
    def write(item):
        if item == 5:
            raise OSError("encoder stopped")

    with pytest.raises(OSError, match="encoder stopped"), WriteBehind(write) as w:
        for i in range(8):
            w.put(i)


def _interrupted_start(monkeypatch) -> None:
    """``Thread.start`` interrupted as Ctrl-C can interrupt it: the thread runs, start() raises."""
    start = threading.Thread.start

    def start_then_interrupt(self):
        start(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(threading.Thread, "start", start_then_interrupt)


def _ends(name: str, within_s: float = 5.0) -> bool:
    deadline = time.monotonic() + within_s
    while any(t.name == name for t in threading.enumerate()):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_an_interrupt_inside_thread_start_still_ends_the_read_ahead_thread(monkeypatch):
    """A thread left running would be inside OpenCV's frame reading when the interpreter exits,
    and the process would abort instead of exiting 130 (seen once in the batch's Ctrl-C test)."""
    _interrupted_start(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        next(read_ahead(iter(range(10_000)), depth=2))
    assert _ends("read-ahead")


def test_an_interrupt_inside_thread_start_still_ends_the_write_behind_thread(monkeypatch):
    _interrupted_start(monkeypatch)
    with pytest.raises(KeyboardInterrupt), WriteBehind(lambda item: None):
        pass
    assert _ends("write-behind")


def test_a_read_ahead_kept_by_a_caller_that_raises_does_not_hang_the_exit():
    """The generator, kept in a variable, is never closed when the caller raises (the traceback holds
    it): the thread must see the interpreter shutting down and end, or the exit would wait forever."""
    script = (
        "import itertools\n"
        "from vidforecast.outputs.overlap import read_ahead\n"
        "frames = read_ahead(itertools.count(), depth=2)\n"
        "for x in frames:\n"
        "    if x == 3:\n"
        "        raise SystemExit(7)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], timeout=60, capture_output=True)
    assert done.returncode == 7, done.stderr.decode()


def test_write_behind_outside_its_with_block_is_refused_instead_of_blocking():
    with pytest.raises(RuntimeError, match="outside its with block"):
        WriteBehind(lambda item: None, depth=1).put(1)
    with WriteBehind(lambda item: None, depth=1) as w:
        w.put(1)
    with pytest.raises(RuntimeError, match="outside its with block"):  # after it: the thread has ended
        w.put(2)


def test_write_behind_left_by_an_error_drops_the_queue_and_does_not_wait_on_a_stalled_write():
    stalled, written = threading.Event(), []

    def write(item):
        written.append(item)
        stalled.wait(30)  # a pipe nobody reads

    start = time.perf_counter()
    with pytest.raises(ValueError, match="render failed"), WriteBehind(write, depth=4, abandon_after_s=0.5) as w:
        for item in range(5):
            w.put(item)
        raise ValueError("render failed")
    assert time.perf_counter() - start < 10  # not the 30 s of the stalled write
    stalled.set()  # the caller's clean-up (killing ffmpeg) unblocks the write
    w._thread.join(5)
    assert written == [0] and not w._thread.is_alive()  # the queued items were not written

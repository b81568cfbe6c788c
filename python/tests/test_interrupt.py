"""Ctrl-C stops a render from Python as it stops the command line, and the render
leaves Python's other threads running."""

import os
import signal
import threading
import time

import pytest
import rayfile
from conftest import DATA

# Minutes of rendering, were it not stopped.
LONG = dict(samples=100000, resolution=(160, 120), progress=False)


def test_keyboard_interrupt_ends_a_long_render_within_a_second():
    scene = rayfile.load(DATA / "cornell.ray")
    sent = []

    def interrupt():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(1.0, interrupt)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            scene.render(**LONG)
        ended = time.monotonic()
    finally:
        timer.cancel()
    assert sent, "the render ended before the signal was sent"
    assert ended - sent[0] < 1.0
    # The module is usable again at once.
    assert scene.render(samples=1, resolution=(16, 12), progress=False).shape == (12, 16, 3)


def test_the_gil_is_released_while_rendering():
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.01)

    counter = threading.Thread(target=count)
    scene = rayfile.load(DATA / "cornell.ray")
    counter.start()
    started = time.monotonic()
    try:
        # One render thread leaves a core to the counting one on a small machine.
        scene.render(samples=8, resolution=(160, 120), threads=1, progress=False)
    finally:
        ended = time.monotonic()
        done.set()
        counter.join()
    during = [t for t in ticks if started < t < ended]
    # A thread that never got the GIL would tick at most once or twice.
    assert ended - started > 0.2, "the render was too short to tell"
    assert len(during) >= (ended - started) / 0.01 / 4

"""Ctrl-C is never lost: the flag set by the handler stops commits and progress."""

from __future__ import annotations

import os
import signal

import pytest

from motionpatterns._interrupt import Interrupted, check_interrupt, interrupted, sigint_caught
from motionpatterns._progress import progress
from motionpatterns.io.atomic import atomic_file, atomic_folder

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="POSIX signals")


def _swallowed_sigint() -> None:
    """Deliver SIGINT and swallow the exception, as a compiled extension may."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs at the next bytecode
            pass
    except KeyboardInterrupt:
        pass


def test_the_handler_raises_a_keyboard_interrupt_and_sets_the_flag() -> None:
    before = signal.getsignal(signal.SIGINT)  # whatever this process had (a test before may
    # have set its own, e.g. SIG_IGN)
    with sigint_caught():
        with pytest.raises(KeyboardInterrupt) as info:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
        assert type(info.value) is Interrupted
        assert interrupted()
    assert not interrupted()  # cleared on the way out
    assert signal.getsignal(signal.SIGINT) is before  # and the handler put back


def test_a_swallowed_interrupt_keeps_a_file_from_being_committed(tmp_path) -> None:
    target = tmp_path / "lib.nc"
    target.write_bytes(b"previous")
    with sigint_caught():
        with pytest.raises(Interrupted), atomic_file(target) as tmp:
            tmp.write_bytes(b"new")
            _swallowed_sigint()
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.nc"]


def test_a_swallowed_interrupt_keeps_a_folder_from_being_committed(tmp_path) -> None:
    with sigint_caught():
        with pytest.raises(Interrupted), atomic_folder(tmp_path / "out") as tmp:
            (tmp / "a.csv").write_text("x\n")
            _swallowed_sigint()
    assert list(tmp_path.iterdir()) == []


def test_progress_stops_at_the_next_item_after_a_swallowed_interrupt() -> None:
    seen = []
    with sigint_caught(), pytest.raises(Interrupted):
        for i in progress(range(10), desc="work"):
            seen.append(i)
            if i == 3:
                _swallowed_sigint()
    assert seen == [0, 1, 2, 3]


def test_without_the_handler_nothing_is_flagged() -> None:
    check_interrupt()  # no SIGINT arrived: nothing raised
    assert not interrupted()


def test_a_sampler_that_swallows_ctrl_c_stops_the_fit(monkeypatch) -> None:
    """The samplers catch Ctrl-C and return what they drew so far; the fit stops there."""
    import importlib

    import numpy as np

    from motionpatterns.io.format import position_trial
    from motionpatterns.recognize import MotionLibrary

    nutpie = importlib.import_module("nutpie")
    density = importlib.import_module("motionpatterns.model.density")
    monkeypatch.setattr(density, "sampler_model", lambda *a, **k: object())

    def swallowing(*args, **kwargs):
        _swallowed_sigint()
        return None  # a run cut short: nothing of it may be used

    monkeypatch.setattr(nutpie, "sample", swallowing)
    s = np.linspace(0.0, 1.0, 200)
    rng = np.random.default_rng(0)
    trials = [
        position_trial(
            2 * s,
            np.c_[10 * np.sin(np.pi * s), 20 * s] + rng.normal(0, 0.1, (200, 2)),
            task="reach",
            trial_id=str(k),
        )
        for k in range(3)
    ]
    with sigint_caught(), pytest.raises(Interrupted):
        MotionLibrary(method="nuts").fit({"reach": trials}, random_seed=0)


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="POSIX interval timers")
def test_an_interrupt_inside_a_finalizer_is_raised_once_it_has_returned(capfd, monkeypatch) -> None:
    import importlib

    # the raise again is put off past the test, which checks it is due and raises it itself
    monkeypatch.setattr(importlib.import_module("motionpatterns._interrupt"), "_RETRY_S", 30.0)

    class Handle:
        def __del__(self) -> None:  # as a file handle collected when Ctrl-C arrives
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass

    with sigint_caught():
        Handle()  # collected at once: the signal arrives inside its finalizer
        # the finalizer returned without raising: the flag is set and the raise is due again
        assert interrupted()
        assert 0.0 < signal.getitimer(signal.ITIMER_REAL)[0] <= 30.0
        with pytest.raises(Interrupted):
            check_interrupt()
    assert "Exception ignored" not in capfd.readouterr().err
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # disarmed on the way out

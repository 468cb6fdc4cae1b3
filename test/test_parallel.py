"""The processes of one model's build (parallel.py): a cached build run in a second process
while the caller goes on, and the cases where it must not run there."""

from __future__ import annotations

import logging
import os
import threading

import numpy as np
import pytest

from tail_buffet_ros import parallel
from tail_buffet_ros.io import cache


def _entry_of_pid(key: str) -> None:
    """A cached build that records which process built it."""
    cache.cached("test-bg", key, lambda: np.array([os.getpid()]), lambda a: {"pid": a}, None)


def _failing(key: str) -> None:
    raise RuntimeError(f"no {key}")


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("TAIL_BUFFET_CACHE", str(tmp_path))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)  # the second core it needs
    # One thread, as in a command's process: earlier tests' Dask clients leave threads in the
    # test process, where nothing may fork (the threaded tests below set their own count).
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    return tmp_path


def _threaded(monkeypatch) -> None:
    """As in a process with a second thread (a node's executor, a Dask worker)."""
    monkeypatch.setattr(threading, "active_count", lambda: 2)


def _builder_pid(key: str) -> int | None:
    entry = cache.load("test-bg", key)
    return None if entry is None else int(entry["pid"][0])


def test_the_build_runs_in_another_process_and_is_done_after_the_block(folder):
    with parallel.in_background(_entry_of_pid, "a"):
        pass
    pid = _builder_pid("a")
    assert pid is not None and pid != os.getpid()


def test_nothing_runs_in_the_background_in_a_threaded_process_or_without_cache(
    folder, monkeypatch
):
    with cache.disabled(), parallel.in_background(_entry_of_pid, "off"):
        pass
    assert _builder_pid("off") is None
    _threaded(monkeypatch)
    with parallel.in_background(_entry_of_pid, "threaded"):
        pass
    assert _builder_pid("threaded") is None


def test_a_failure_in_the_background_is_logged_not_raised(folder, caplog):
    with caplog.at_level(logging.INFO, logger="tail_buffet_ros.parallel"):
        with parallel.in_background(_failing, "x"):
            pass
    assert "no x" in caplog.text


def test_an_error_in_the_block_is_raised(folder):
    with pytest.raises(ValueError, match="in the block"):
        with parallel.in_background(_entry_of_pid, "b"):
            raise ValueError("in the block")


def test_a_forked_call_returns_its_value_from_a_child_that_shares_this_memory(folder):
    lock = threading.Lock()  # unpicklable: only a forked child, not a pool's worker, has it
    with parallel.forked(lambda: (os.getpid(), lock.locked(), parallel.process_count(2))) as p:
        assert p.in_child
        pid, locked, nested = p.result()
    assert pid != os.getpid() and locked is False
    assert nested == 1  # the child spreads nothing further: the cores are taken


def test_a_forked_call_raises_its_error_here(folder):
    def fails():
        raise KeyError("in the child")

    with parallel.forked(fails) as p, pytest.raises(KeyError, match="in the child"):
        p.result()


def test_a_forked_call_runs_here_in_a_threaded_process(folder, monkeypatch):
    _threaded(monkeypatch)
    with parallel.forked(os.getpid) as p:
        assert not p.in_child and p.result() == os.getpid()


def test_a_process_with_a_live_thread_counts_as_threaded():
    """The rule the two tests above stand on: a second live thread is seen (and is not by the
    time it has ended), whatever the suite's other threads."""
    before = threading.active_count()
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert threading.active_count() == before + 1 and parallel.process_count(2, 2) == 1
    finally:
        stop.set()
        thread.join()

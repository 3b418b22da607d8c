"""The daemon's worker threads behind its loop (service/daemon/runner.py): each thread's own
nice, read back from the kernel's /proc record of that thread, not from the function set it."""

import os
import sys
import threading

import pytest

from service.daemon.runner import BACKGROUND_NICE, background_thread, lower_workers

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="per-thread nice is Linux's")


def proc_nice(tid: int) -> int:
    stat = open(f"/proc/self/task/{tid}/stat").read()
    return int(stat[stat.rfind(")") + 2:].split()[16])  # field 19 of proc(5): nice


def test_workers_go_behind_the_main_thread_once_and_the_main_thread_stays():
    base = proc_nice(threading.get_native_id())
    want = min(base + BACKGROUND_NICE, 19)
    release, seen = threading.Event(), {}

    def executor_worker():
        background_thread()
        background_thread()  # twice: still BACKGROUND_NICE behind, not twice as far
        seen["executor"] = proc_nice(threading.get_native_id())
        release.wait(5.0)

    workers = [threading.Thread(target=executor_worker),
               threading.Thread(target=release.wait, args=(5.0,))]
    for w in workers:
        w.start()
    try:
        done: set[int] = set()
        lower_workers(done)
        lower_workers(done)
        assert workers[1].native_id in done and threading.get_native_id() not in done
        assert proc_nice(workers[1].native_id) == want
        assert seen.get("executor", want) == want
        assert proc_nice(threading.get_native_id()) == base == os.getpriority(
            os.PRIO_PROCESS, os.getpid())
    finally:
        release.set()
        for w in workers:
            w.join(5.0)
    assert seen["executor"] == want

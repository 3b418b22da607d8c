"""``WorkerThread``: one daemon thread woken through a condition, closed within a bound.

    class Worker(WorkerThread):
        def __init__(self): super().__init__("name")      then self._cond, self._stop
        def _run(self): ...                                 waits on self._cond, returns on _stop
    w.start(); ...; w.close(timeout) -> True once the thread has ended

Shared by the map updater (service/map_updater.py) and the site map's worker
(service/daemon/site_source.py).
"""

from __future__ import annotations

import threading


class WorkerThread:
    def __init__(self, name: str) -> None:
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        raise NotImplementedError

    def start(self) -> None:
        self._thread.start()

    def close(self, timeout: float = 5.0) -> bool:
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

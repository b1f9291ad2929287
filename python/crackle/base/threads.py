"""Work beside the caller: the few steps of a run that wait on code without the GIL (the
core, Pillow's resampling, zlib, large numpy operations) run in threads while the caller goes
on (performance issue #16)."""

from __future__ import annotations

import threading


class Beside:
    """``fn(*args)`` in a thread beside the caller: :meth:`result` waits for it and returns its
    value or raises its exception; :meth:`wait` only waits (for cleaning up after a failure:
    whatever the thread writes is finished before its folder can be removed)."""

    def __init__(self, fn, *args, name: str = "crackle-beside"):
        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, args=(fn, args), name=name, daemon=True)
        self._thread.start()

    def _run(self, fn, args) -> None:
        try:
            self._value = fn(*args)
        except BaseException as exc:  # handed to the caller by result()
            self._error = exc

    def wait(self) -> None:
        while self._thread.is_alive():
            try:
                self._thread.join()
            except KeyboardInterrupt:  # an interrupt still waits: the thread may be writing
                continue

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value

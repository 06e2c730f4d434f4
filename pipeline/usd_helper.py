"""The USD export of a CLI job in a helper process, so that loading usd-core does not lengthen the job.

Why: a process pays 0.1-0.4 s (on the bench VM) to load usd-core's libraries, as long as parsing and unrolling two
2000-frame clips, and a retime writes its USD only at the very end. :meth:`UsdHelper.start` forks a helper at the
start of a CLI command, before numpy or anything else with threads is loaded; the helper loads usd-core while the
job runs, then turns the job's motion into USD bytes (:func:`pipeline.usd.usd_bytes`, the same function, so the
same bytes) while the CLI formats the BVH. Unless the helper fails, the CLI process never loads usd-core.

The helper only saves time; it never changes a result. Any failure of the helper (it cannot be forked, it died,
it raised, it timed out, the request cannot be pickled) makes :meth:`UsdHelper.submit`'s result compute the bytes
in the calling process instead, so that an error is raised there, with its own type and message, exactly as
without the helper. POSIX only (``os.fork``); elsewhere :meth:`UsdHelper.start` returns None and the export runs
in-process.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import time
from collections.abc import Callable
from typing import Any

__all__ = ["UsdHelper"]

#: Longest wait for the helper, per request, before the export is done in-process instead (seconds): for taking
#: the request and, separately, for answering it.
TIMEOUT_S = 600.0
_HEADER = struct.Struct("<Q")  # length of the pickled message that follows
#: Signals that must not reach the child between the fork and its own handlers (Ctrl-C goes to the whole process
#: group: a KeyboardInterrupt there would unwind into the caller's code in the child).
_FORK_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT}


class UsdHelper:
    """A forked helper process that answers :func:`pipeline.usd.usd_bytes` requests, one at a time."""

    def __init__(self, pid: int, to_helper: int, from_helper: int, max_requests: int | None = None) -> None:
        self.pid = pid
        self._to = to_helper
        self._from = from_helper
        self._left = max_requests  # requests the helper still answers (None: any number)
        self._waiting: object | None = None  # the request whose reply is not read yet
        self.closed = False

    @classmethod
    def start(cls, max_requests: int | None = None) -> UsdHelper | None:
        """Fork the helper, which starts loading usd-core at once; None where ``os.fork`` is unavailable or fails.

        With ``max_requests``, the helper exits right after its last answer (a CLI job makes one USD); later
        requests are computed in-process. Call it before importing numpy (numpy's BLAS starts threads, and only
        the forking thread survives a fork).
        """
        if not hasattr(os, "fork"):
            return None
        try:
            req_r, req_w = os.pipe()
        except OSError:
            return None
        try:
            rep_r, rep_w = os.pipe()
        except OSError:
            _close(req_r, req_w)
            return None
        parent = os.getpid()
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _FORK_SIGNALS)
        try:
            pid = os.fork()
            if pid == 0:
                for sig in _FORK_SIGNALS:  # the helper dies at once on these: no Python handler, no atexit
                    signal.signal(sig, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
                _keep_only_fds(req_r, rep_w)  # so that another helper's pipes see EOF when their owner closes them
                os._exit(_serve(req_r, rep_w, max_requests))
        except OSError:
            _close(req_r, req_w, rep_r, rep_w)
            return None
        finally:
            if os.getpid() != parent:  # the child, whatever went wrong: never back into the caller's code
                os._exit(1)
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        _close(req_r, rep_w)
        return cls(pid, req_w, rep_r, max_requests)

    def submit(self, motion: Any, **kwargs: Any) -> Callable[[], bytes]:
        """Send ``usd_bytes(motion, **kwargs)`` to the helper; returns a function that waits for the bytes.

        The function returns what :func:`pipeline.usd.usd_bytes` returns for the same arguments, computed in this
        process if the helper fails or was closed before the answer was read; calling it again returns the same
        bytes. While one request is unanswered, another is computed in-process.
        """
        token = None
        if not self.closed and self._waiting is None and self._left != 0:
            try:
                data = pickle.dumps((motion, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - not picklable: the in-process export will say what is wrong, if anything
                data = None
            if data is not None:
                try:
                    _write_all(self._to, _HEADER.pack(len(data)) + data, time.monotonic() + TIMEOUT_S)
                    token = self._waiting = object()
                    if self._left is not None:
                        self._left -= 1
                except OSError:
                    self.close()
        answer: list[bytes] = []

        def result() -> bytes:
            if not answer:
                data = self._reply(token) if token is not None else None
                if data is None:
                    from pipeline.usd import usd_bytes

                    data = usd_bytes(motion, **kwargs)
                answer.append(data)
            return answer[0]

        return result

    def _reply(self, token: object) -> bytes | None:
        """The helper's bytes for the request ``token``, or None if it failed (raised, died, timed out) or if this
        helper was closed meanwhile."""
        if self.closed or token is not self._waiting:
            return None
        try:
            status, data = _recv(self._from, time.monotonic() + TIMEOUT_S)
        except Exception:  # noqa: BLE001 - EOF, a timeout, a broken pickle: all mean the helper failed
            status, data = "failed", None
        self._waiting = None
        if status != "ok" or not isinstance(data, bytes):
            self.close()
            return None
        return data

    def close(self) -> None:
        """Stop the helper and reap it (it has nothing to flush: killing it is safe whatever it is doing)."""
        if self.closed:
            return
        self.closed = True
        self._waiting = None
        _close(self._to, self._from)
        try:
            os.kill(self.pid, signal.SIGKILL)  # our unreaped child (or its zombie): the pid cannot be reused yet
            os.waitpid(self.pid, 0)
        except (ChildProcessError, ProcessLookupError):
            pass

    def __enter__(self) -> UsdHelper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(requests: int, replies: int, max_requests: int | None) -> int:
    """The helper's loop: load usd-core, then answer requests until the request pipe closes or ``max_requests``
    are answered. Returns the exit code (1 if anything outside an export failed)."""
    try:
        import numpy as np
        from pxr import Gf, Sdf, Vt  # noqa: F401 - the point of the helper: load usd-core while the job runs

        from pipeline.motion import Joint, Motion, Skeleton
        from pipeline.usd import usd_bytes

        # One tiny export first: usd-core sets up its file formats and value types at the first layer it writes
        # (about 25 ms), which is then done before the job's request arrives.
        rotation = ("Zrotation", "Xrotation", "Yrotation")
        tiny = Skeleton((Joint("Hips", -1, (0.0, 1.0, 0.0), ("Xposition", "Yposition", "Zposition", *rotation)),
                         Joint("Knee", 0, (0.0, -0.5, 0.0), rotation)))  # fmt: skip
        usd_bytes(Motion(tiny, np.zeros((2, tiny.n_channels)), 1.0 / 30.0), meters_per_unit=1.0, metadata={"w": 1})
        answered = 0
        while max_requests is None or answered < max_requests:
            try:
                motion, kwargs = _recv(requests, None)
            except EOFError:
                return 0
            try:
                reply: tuple[str, Any] = ("ok", usd_bytes(motion, **kwargs))
            except Exception as exc:  # noqa: BLE001 - the caller recomputes in-process and raises it there
                reply = ("error", repr(exc))
            data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
            _write_all(replies, _HEADER.pack(len(data)) + data, None)
            answered += 1
        return 0
    except BaseException:  # noqa: BLE001 - the caller sees EOF and exports in-process
        return 1


def _write_all(fd: int, data: bytes, deadline: float | None) -> None:
    """Write all of ``data`` to the pipe ``fd``; TimeoutError (an OSError) if ``deadline`` (monotonic s) passes."""
    view = memoryview(data)
    if deadline is not None:
        os.set_blocking(fd, False)  # short writes, each after poll says the pipe has room
    while view:
        if deadline is not None:
            _wait_for(fd, select.POLLOUT, deadline)
        try:
            view = view[os.write(fd, view):]
        except BlockingIOError:
            continue


def _recv(fd: int, deadline: float | None) -> Any:
    """The next pickled message from the pipe ``fd`` (a length header, then the pickle). EOFError at its end."""
    (size,) = _HEADER.unpack(_read_exactly(fd, _HEADER.size, deadline))
    return pickle.loads(_read_exactly(fd, size, deadline))


def _read_exactly(fd: int, size: int, deadline: float | None) -> bytes:
    """``size`` bytes from the pipe ``fd``: EOFError if it closes first, TimeoutError if ``deadline`` passes."""
    chunks: list[bytes] = []
    left = size
    while left:
        if deadline is not None:
            _wait_for(fd, select.POLLIN, deadline)
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            raise EOFError("the helper's pipe closed")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _wait_for(fd: int, event: int, deadline: float) -> None:
    """Block until ``fd`` is ready for ``event`` (or closed at the other end); TimeoutError after ``deadline``."""
    poller = select.poll()
    poller.register(fd, event)
    left = deadline - time.monotonic()
    if left <= 0 or not poller.poll(left * 1000.0):
        raise TimeoutError("the USD helper did not answer in time")


def _keep_only_fds(*keep: int) -> None:
    """Close every file descriptor above stderr except ``keep`` (the helper's own pipe ends)."""
    low = 3
    for fd in sorted(keep):
        os.closerange(low, fd)
        low = fd + 1
    os.closerange(low, os.sysconf("SC_OPEN_MAX") if hasattr(os, "sysconf") else 65536)


def _close(*fds: int) -> None:
    for fd in fds:
        try:
            os.close(fd)
        except OSError:
            pass

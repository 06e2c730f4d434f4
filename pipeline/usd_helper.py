"""The USD export of a CLI job in a helper process, so that loading usd-core does not lengthen the job.

Why: a process pays 0.1-0.4 s (on the bench VM) to load usd-core's libraries, as long as parsing and unrolling two
2000-frame clips, and a retime writes its USD only at the very end. :meth:`UsdHelper.start` forks a helper at the
start of a CLI command, before numpy or anything else with threads is loaded; the helper loads usd-core while the
job runs, then turns the job's motion into USD bytes (:func:`pipeline.usd.usd_bytes`, the same function, so the
same bytes) while the CLI formats the BVH. The CLI process itself never loads usd-core.

The helper only saves time; it never changes a result. Any failure of the helper (it cannot be forked, it died,
it raised) makes :meth:`UsdHelper.submit`'s result compute the bytes in the calling process instead, so that an
error is raised there, with its own type and message, exactly as without the helper. POSIX only (``os.fork``);
elsewhere :meth:`UsdHelper.start` returns None and the export runs in-process.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
from collections.abc import Callable
from typing import Any

__all__ = ["UsdHelper"]

#: Longest wait for the helper's answer before the export is done in-process instead (seconds).
REPLY_TIMEOUT_S = 600.0
_HEADER = struct.Struct("<Q")  # length of the pickled message that follows


class UsdHelper:
    """A forked helper process that answers :func:`pipeline.usd.usd_bytes` requests, one at a time."""

    def __init__(self, pid: int, to_helper: int, from_helper: int, max_requests: int | None = None) -> None:
        self.pid = pid
        self._to = to_helper
        self._from = from_helper
        self._left = max_requests  # requests the helper still answers (None: any number)
        self._busy = False  # a request was sent and its reply not read yet
        self._idle = False  # the helper has answered and waits for the next request (it exits at once on EOF)
        self.closed = False

    @classmethod
    def start(cls, max_requests: int | None = None) -> UsdHelper | None:
        """Fork the helper, which starts loading usd-core at once; None where ``os.fork`` is unavailable or fails.

        With ``max_requests``, the helper exits right after its last answer (a CLI job makes one USD: the helper is
        then gone by the time the files are written, and :meth:`close` has nothing to wait for); later requests
        are computed in-process. Call it before importing numpy (numpy's BLAS starts threads, and only the forking
        thread survives a fork).
        """
        if not hasattr(os, "fork"):
            return None
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        try:
            pid = os.fork()
        except OSError:
            for fd in (req_r, req_w, rep_r, rep_w):
                os.close(fd)
            return None
        if pid == 0:  # the helper: never returns into the caller's code
            code = 1
            try:
                os.close(req_w)
                os.close(rep_r)
                code = _serve(req_r, rep_w, max_requests)
            except BaseException:  # noqa: BLE001 - a helper must exit, whatever happened (Ctrl-C included)
                pass
            finally:
                os._exit(code)
        os.close(req_r)
        os.close(rep_w)
        return cls(pid, req_w, rep_r, max_requests)

    def submit(self, motion: Any, **kwargs: Any) -> Callable[[], bytes]:
        """Send ``usd_bytes(motion, **kwargs)`` to the helper; returns a function that waits for the bytes.

        The function returns what :func:`pipeline.usd.usd_bytes` returns for the same arguments, computed in this
        process if the helper fails; calling it again returns the same bytes.
        """
        sent = False
        if not self.closed and not self._busy and self._left != 0:
            try:
                _send(self._to, (motion, kwargs))
                sent = self._busy = True
                if self._left is not None:
                    self._left -= 1
            except OSError:
                self.close()
        answer: list[bytes] = []

        def result() -> bytes:
            if not answer:
                data = self._reply() if sent else None
                if data is None:
                    from pipeline.usd import usd_bytes

                    data = usd_bytes(motion, **kwargs)
                answer.append(data)
            return answer[0]

        return result

    def _reply(self) -> bytes | None:
        """The helper's bytes, or None if it failed (it raised, died or took too long)."""
        try:
            ready, _, _ = select.select([self._from], [], [], REPLY_TIMEOUT_S)
            status, data = _recv(self._from) if ready else ("timeout", None)
        except (OSError, EOFError, pickle.UnpicklingError):
            status, data = "died", None
        self._busy = False
        if status != "ok" or not isinstance(data, bytes):
            self.close()
            return None
        self._idle = True
        return data

    def close(self) -> None:
        """Stop the helper (it exits when its request pipe closes) and reap it."""
        if self.closed:
            return
        self.closed = True
        for fd in (self._to, self._from):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            if not self._idle:
                # Still loading usd-core, or building a layer nobody will read: no reason to wait for it.
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
        except (ChildProcessError, ProcessLookupError):
            pass

    def __enter__(self) -> UsdHelper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(requests: int, replies: int, max_requests: int | None) -> int:
    """The helper's loop: load usd-core, then answer requests until the request pipe closes or ``max_requests``
    are answered. Returns 0."""
    import numpy as np
    from pxr import Gf, Sdf, Vt  # noqa: F401 - the point of the helper: load usd-core while the job runs

    from pipeline.motion import Joint, Motion, Skeleton
    from pipeline.usd import usd_bytes

    # One tiny export first: usd-core sets up its file formats and value types at the first layer it writes
    # (about 25 ms), which is then done before the job's request arrives.
    rotation = ("Zrotation", "Xrotation", "Yrotation")
    tiny = Skeleton((Joint("Hips", -1, (0.0, 1.0, 0.0), ("Xposition", "Yposition", "Zposition", *rotation)),
                     Joint("Knee", 0, (0.0, -0.5, 0.0), rotation)))  # fmt: skip
    usd_bytes(Motion(tiny, np.zeros((2, tiny.n_channels)), 1.0 / 30.0), meters_per_unit=1.0, metadata={"warm": 1})
    answered = 0
    while max_requests is None or answered < max_requests:
        try:
            motion, kwargs = _recv(requests)
        except EOFError:
            return 0
        try:
            reply: tuple[str, Any] = ("ok", usd_bytes(motion, **kwargs))
        except Exception as exc:  # noqa: BLE001 - the caller recomputes in-process and raises it there
            reply = ("error", repr(exc))
        _send(replies, reply)
        answered += 1
    return 0


def _send(fd: int, message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _recv(fd: int) -> Any:
    (size,) = _HEADER.unpack(_read_exactly(fd, _HEADER.size))
    return pickle.loads(_read_exactly(fd, size))


def _read_exactly(fd: int, size: int) -> bytes:
    chunks: list[bytes] = []
    left = size
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            raise EOFError("the helper's pipe closed")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)

"""The daemon's latched e-stop, kept across restarts in a state file (``<state dir>/estop.json``).

Where: ``[state] dir`` in the config; unset, ``$STATE_DIRECTORY`` (systemd sets it from the
unit's ``StateDirectory=``: ``/var/lib/pioneer-bridge`` for the shipped unit); neither set: not
persisted (a daemon run by hand, the tests), said once in the log and in ``status``.

Every engage and clear rewrites the file atomically (a temporary file in the same directory,
``fsync``, ``rename`` over the old one, ``fsync`` of the directory), so a crash or power cut
leaves the old state or the new one, never half a file.

Start-up (``EstopStore.load``):

* file present and valid: its state; an engaged e-stop comes back engaged, with when and why.
* first start: no file and no ``.estop-initialised`` marker in the directory: the daemon writes
  a clear ``estop.json`` and the marker, and logs it.
* the marker is there but the file is gone, or the file is unreadable or corrupt, or the
  directory cannot be made or written: an error (``status.state_error``) and the e-stop is
  **engaged**, never silently cleared. Clearing it (``pioneer-estop clear``) writes a fresh file
  and ends the error.

While running, ``verify()`` (from the status the daemon publishes, at most once a second) checks
that the file is still there and parses; a file deleted or damaged under a running daemon is
reported in ``status.state_error`` at once (the e-stop state in memory is unchanged; the next
engage or clear rewrites the file).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import logging
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

STATE_FILE = "estop.json"
MARKER = ".estop-initialised"
VERSION = 1


@dataclass(frozen=True)
class Restored:
    """What the daemon starts with: ``engaged`` and the words for ``status.mode_detail``."""

    engaged: bool
    detail: str = ""


def state_dir(configured: Path | None, environ: Mapping[str, str] | None = None) -> Path | None:
    """``configured``, else the first entry of ``$STATE_DIRECTORY``, else None (not persisted)."""
    if configured is not None:
        return configured
    env = os.environ if environ is None else environ
    first = env.get("STATE_DIRECTORY", "").split(":")[0]
    return Path(first) if first else None


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by a file holding ``text``, atomically and durably (OSError on failure)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


class EstopStore:
    """The state file of one daemon; ``error`` is what ``status.state_error`` reports."""

    def __init__(self, directory: Path | None, verify_every: float = 1.0) -> None:
        self.directory = directory
        self.error: str | None = None
        self.verify_every = verify_every  # s (monotonic) between checks while running
        self._next_verify = 0.0
        self._verify_error = False  # ``error`` was set by verify(), not by load() or save()

    @property
    def path(self) -> Path | None:
        return self.directory / STATE_FILE if self.directory is not None else None

    def _fail(self, text: str) -> Restored:
        self.error = text
        log.error("%s; e-stop engaged until cleared", text)
        return Restored(True, f"{text}; e-stop engaged until cleared")

    def load(self) -> Restored:
        d, path = self.directory, self.path
        if d is None or path is None:
            log.warning("e-stop state not persisted (set state.dir or run under systemd)")
            return Restored(False)
        try:
            d.mkdir(parents=True, exist_ok=True)
            raw = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            if (d / MARKER).exists():
                return self._fail(f"e-stop state file {path} is missing (it existed before)")
            try:  # first start in this directory
                self._write(False, "first start")
                write_atomic(d / MARKER, _now() + "\n")
            except OSError as e:
                return self._fail(f"cannot write e-stop state in {d}: {e.strerror}")
            log.info("e-stop state: first start, wrote %s (clear)", path)
            return Restored(False)
        except (OSError, UnicodeDecodeError) as e:
            why = e.strerror if isinstance(e, OSError) else "not UTF-8 text"
            return self._fail(f"e-stop state file {path} is unreadable: {why}")
        try:
            doc = json.loads(raw)
            engaged, since, reason = doc["engaged"], doc["since"], doc["reason"]
            if not isinstance(engaged, bool) or doc.get("version") != VERSION:
                raise ValueError("bad engaged/version")
        except (ValueError, KeyError, TypeError):
            return self._fail(f"e-stop state file {path} is corrupt")
        if not engaged:
            return Restored(False)
        text = f"e-stop engaged before the restart (at {since}: {reason}); clear it to drive"
        log.warning("%s", text)
        return Restored(True, text)

    def verify(self) -> None:
        """While running, at most every ``verify_every`` s: the file must still be there and
        parse; if not, ``error`` says so (the next engage or clear rewrites it)."""
        now = time.monotonic()
        path = self.path
        if path is None or now < self._next_verify:
            return
        self._next_verify = now + self.verify_every
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            ok = isinstance(doc, dict) and isinstance(doc.get("engaged"), bool)
            problem = "" if ok else "is corrupt"
        except FileNotFoundError:
            problem = "disappeared"
        except (OSError, UnicodeDecodeError, ValueError):
            problem = "is unreadable or corrupt"
        if problem and self.error is None:
            self.error = f"e-stop state file {path} {problem} while running"
            self._verify_error = True
            log.error("%s", self.error)
        elif not problem and self._verify_error:
            self.error, self._verify_error = None, False

    def _write(self, engaged: bool, reason: str) -> None:
        assert self.path is not None
        doc = {"version": VERSION, "engaged": engaged, "since": _now(), "reason": reason}
        write_atomic(self.path, json.dumps(doc) + "\n")

    def save(self, engaged: bool, reason: str) -> None:
        """Record an engage or a clear; a failure is reported in ``error`` (the in-memory e-stop
        is unchanged: an engage still holds, it is just not durable)."""
        if self.directory is None:
            return
        try:
            self._write(engaged, reason)
            if not (self.directory / MARKER).exists():
                write_atomic(self.directory / MARKER, _now() + "\n")
        except OSError as e:
            self.error = f"cannot write e-stop state {self.path}: {e.strerror}"
            log.error("%s", self.error)
            return
        self.error, self._verify_error = None, False

"""One run per store at a time: a lock file beside a local store (``<store>.lock``).

Two ``pipeline run`` commands on one store (a study launched twice, two terminals) would
both compute every pending case, and a second run creating the store while the first
fills it could replace its template. The second run is refused instead, with one line
naming the running one. A lock left by a killed run is taken over when its process is gone
(same host); from another host it cannot be checked, and the message says how to remove
it. Stores given as fsspec URLs are not locked (object stores have no exclusive create).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket

from .errors import StoreError


def lock_path(store: str) -> str:
    """The lock file of a local store path."""
    return os.path.abspath(str(store).rstrip("/\\")) + ".lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


@contextlib.contextmanager
def run_lock(store: str, what: str = "run"):
    """Hold the store's lock for the duration of a run.

    Parameters
    ----------
    store : str
        Store path; URLs (``scheme://``) are not locked.
    what : str
        Recorded in the lock (shown to a refused second run).

    Raises
    ------
    StoreError
        Another live run holds the lock (or one on another host did and left it).
    """
    if "://" in str(store):
        yield
        return
    path = lock_path(store)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    me = {"pid": os.getpid(), "host": socket.gethostname(), "what": what,
          "since": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            break
        except FileExistsError:
            other = _read(path)
            same_host = other.get("host") == me["host"]
            pid = other.get("pid")
            if same_host and isinstance(pid, int) and not _alive(pid):
                # a killed run's lock: its process is gone, take over
                with contextlib.suppress(FileNotFoundError):
                    os.remove(path)
                continue
            who = (f"pid {pid} on {other.get('host', '?')} since {other.get('since', '?')}"
                   if other else "a lock file that cannot be read")
            hint = ("wait for it to finish or stop it" if same_host else
                    f"if that run is gone, delete {path}")
            raise StoreError(f"{store}: another run is writing this store ({who}); {hint}, "
                             "or use another --store") from None
    else:  # pragma: no cover - lost the race twice
        raise StoreError(f"{store}: could not take the lock {path}; retry")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(me, f)
    try:
        yield
    finally:
        if _read(path).get("pid") == me["pid"]:
            with contextlib.suppress(FileNotFoundError):
                os.remove(path)

"""Atomic, durable file writing: a file appears under its name only when
complete, and once it has its name it survives a power cut.

A temporary file is named ``.NAME.tmp-PID-HOST-TOKEN.SUFFIX`` next to its
target (hidden; the suffix kept, since some writers choose the format by
it).  A writer killed before the rename leaves only such a file;
:func:`find_stray_temporaries` finds those of writers that are no longer
alive on this host and :func:`clean_stray_temporaries` deletes them.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import socket
from pathlib import Path


def _host_tag(host: str | None = None) -> str:
    """This host's name as it appears in temporary names (letters, digits, _)."""
    return re.sub(r"[^A-Za-z0-9]", "_", host if host is not None else socket.gethostname())[:64] or "_"


#: ``.NAME.tmp-PID-HOST-TOKEN.SUFFIX`` (this netfrac) or ``.NAME.tmp-PID.SUFFIX``
#: (earlier netfrac, which did not record the host)
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)(?:-(?P<host>[A-Za-z0-9_]+)-(?P<token>[0-9a-f]{8}))?(?:\.[^.]*)?$")


def temporary_name(path) -> Path:
    """The hidden temporary path :func:`atomic_path` writes ``path`` under."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{_host_tag()}-{secrets.token_hex(4)}{path.suffix}")


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_directory(directory: Path) -> None:
    """fsync a folder, so that a rename in it is on disk.  File systems that
    cannot fsync a folder (EINVAL, ENOTSUP, EBADF on some network and FUSE
    mounts) are let be; other errors are raised."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        if exc.errno in (errno.EACCES, errno.EPERM):
            return
        raise
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF, getattr(errno, "EOPNOTSUPP", errno.ENOTSUP)):
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; when the block finishes,
    fsync the file, rename it onto ``path`` and fsync the folder, so that a
    file under its final name is complete and on disk.  If the block raises
    the temporary file is deleted; a killed writer leaves at most a hidden
    ``.NAME.tmp-PID-HOST-TOKEN`` file (see :func:`clean_stray_temporaries`),
    never a file that looks finished."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    _fsync_directory(path.parent)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host: one of another user counts,
    a zombie (dead, not yet reaped by its parent) does not."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # EPERM: it exists, another user's (or cannot tell: keep its files)
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
        end = stat.rindex(b")")
        return stat[end + 2:end + 3] not in (b"Z", b"X")
    except (OSError, ValueError):
        return True  # no /proc (not Linux): os.kill said it exists


def parse_temporary(name: str) -> dict | None:
    """``{"target", "pid", "host"}`` of a temporary file name (host None for the
    names of earlier netfrac, which wrote on this host only), or None if
    ``name`` is not one."""
    m = _TEMPORARY.match(name)
    if m is None:
        return None
    return {"target": m["name"], "pid": int(m["pid"]), "host": m["host"]}


def find_stray_temporaries(folder) -> list[Path]:
    """The temporary files in ``folder`` (not its subfolders) whose writer is
    dead: written on this host by a process id that no longer exists.  A
    temporary of another host is never stray here (its writer may be alive
    there); one without a host in its name (earlier netfrac) counts as this
    host's.  A missing folder has none."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    me = _host_tag()
    out = []
    for p in sorted(folder.iterdir()):
        info = parse_temporary(p.name) if p.name.startswith(".") else None
        if info is None or not p.is_file():
            continue
        if info["host"] not in (None, me):
            continue
        if not pid_alive(info["pid"]):
            out.append(p)
    return out


def clean_stray_temporaries(folder) -> list[Path]:
    """Delete :func:`find_stray_temporaries` of ``folder``; returns the paths
    deleted (one that vanished meanwhile is left out)."""
    removed = []
    for p in find_stray_temporaries(folder):
        try:
            p.unlink()
        except FileNotFoundError:
            continue
        removed.append(p)
    return removed

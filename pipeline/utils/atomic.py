"""Write outputs so that a failure never leaves a half-written file or directory behind.

Temporary names carry the writer's pid (``.<name>.<pid>.<random>.tmp`` / ``.partial``): a process killed with
SIGKILL cannot clean up, so the next write of the same path removes the leftovers of writers that are no
longer alive (:func:`remove_stale`), and restores ``.<name>.old`` when a kill landed between moving the old
output aside and moving the new one in. ``.dvcignore`` keeps such names out of DVC's directory hashes
meanwhile. (The pid check is per machine: on a shared file system a live writer on another host is not
seen, which is why only names of this host's dead processes are removed.)

Permissions are those of a plain ``open()`` / ``mkdir``: files ``0666 & ~umask`` and folders ``0777 & ~umask``
(0644 / 0755 under the usual umask 022), not the private 0600 / 0700 of ``mkstemp`` / ``mkdtemp``, so
metrics, reports and DVC-cached outputs stay readable by the other users of a shared machine or cache.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Iterator


def current_umask() -> int:
    """The process umask, read without changing it where /proc allows (no window with umask 0)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _prefix(path: Path) -> str:
    return f".{path.name}.{socket.gethostname()}-{os.getpid()}."


def remove_stale(path: str | Path) -> list[Path]:
    """Remove the temporary siblings of ``path`` left by dead writers on this host; returns what was removed.

    Also puts back ``.<name>.old`` (the previous complete output) when ``path`` itself is missing: a writer
    was killed between its two renames."""
    path = Path(path)
    parent, removed = path.parent, []
    if not parent.is_dir():
        return removed
    host = socket.gethostname()
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.{re.escape(host)}-(\d+)\..*\.(tmp|partial)$")
    for entry in parent.iterdir():
        m = pattern.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    entry.unlink()
            removed.append(entry)
    old = path.with_name(f".{path.name}.old")
    if old.exists():
        if path.exists():
            shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()
        else:
            os.replace(old, path)
        removed.append(old)
    return removed


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(path)
    fd, tmp = tempfile.mkstemp(prefix=_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())  # mkstemp makes it 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary directory that replaces ``path`` only if the block succeeds.

    On failure the temporary directory is removed and an existing ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(path)
    tmp = Path(tempfile.mkdtemp(prefix=_prefix(path), suffix=".partial", dir=path.parent))
    os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes it 0700; the result should look like any mkdir
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    replace_folder(tmp, path)


def replace_folder(src: str | Path, dst: str | Path) -> None:
    """Move the finished folder ``src`` to ``dst`` (same file system), replacing a previous ``dst``: the old
    one is renamed to ``.<name>.old`` first, so ``dst`` is at every moment the old or the new folder."""
    src, dst = Path(src), Path(dst)
    old = None
    if dst.exists():
        old = dst.with_name(f".{dst.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(dst, old)
    os.replace(src, dst)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)

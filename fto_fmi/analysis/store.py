"""Where logs come from and outputs go: local paths or any URL fsspec reaches (``s3://``, ``gs://``,
``memory://``, ``file://``…).

Inputs: :func:`expand_inputs` (paths, globs, URLs with globs), :func:`local_input` (a remote input copied to
a local temporary file or folder for the readers, removed afterwards), :func:`input_stamp` (size + checksum,
for ``--resume``). Outputs: :class:`OutputRoot` publishes a log's finished local folder at ``OUT/<name>/``:
locally by renaming the folder into place (old or new, never half); on an object store, where folders
cannot be renamed, by removing the old ``summary.json`` first, uploading the files, then ``summary.json``
last — a folder counts as complete only when its ``summary.json`` is there and names every file.
"""

from __future__ import annotations

import contextlib
import functools
import glob
import hashlib
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ..atomic import write_text_atomic
from ..errors import ParameterError
from .summary import InputStamp, LogSummary

#: Protocols whose files live in one process's memory (a cluster's workers cannot read them).
PROCESS_LOCAL = frozenset({"memory"})

#: Bytes read at a time when hashing.
HASH_BLOCK = 1 << 20


def protocol(path: str | os.PathLike[str]) -> str | None:
    """The URL's protocol (``s3``, ``memory``…), None for a plain local path."""
    text = os.fspath(path)
    if "://" not in text:
        return None
    return text.split("://", 1)[0].lower()


def is_url(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a URL handled by fsspec (``file://`` included)."""
    return protocol(path) is not None


def filesystem(url: str) -> tuple[Any, str]:
    """(fsspec filesystem, path inside it) of a URL; a missing fsspec or protocol is one clear error."""
    try:
        import fsspec
    except ImportError:
        raise ParameterError(f"{url}: URLs need fsspec (pip install fsspec)") from None
    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        raise ParameterError(f"{url}: cannot open this kind of URL ({exc})") from None


def _has_magic(text: str) -> bool:
    return any(c in text for c in "*?[")


def expand_inputs(items: Sequence[str], what: str = "log") -> list[str]:
    """Every input named: local paths as given, local globs and URL globs expanded (sorted); a name that
    matches nothing is an error naming it."""
    from ..logs.rosbag2 import is_bag

    out: list[str] = []
    for item in items:
        if is_url(item):
            fs, inner = filesystem(item)
            proto = protocol(item)
            if _has_magic(inner):
                found = sorted(fs.glob(inner))
                if not found:
                    raise ParameterError(f"{what} {item}: no file matches")
                out += [fs.unstrip_protocol(p) if proto != "file" else f"file://{p}" for p in found]
            elif fs.exists(inner):
                out.append(item)
            else:
                raise ParameterError(f"{what} {item}: no such file")
            continue
        paths = [Path(p) for p in sorted(glob.glob(item))] if not Path(item).exists() and _has_magic(item) else [
            Path(item)]
        if not paths:
            raise ParameterError(f"{what} {item}: no file matches")
        for path in paths:
            if path.is_dir():
                if is_bag(path):
                    out.append(str(path))
                    continue
                raise ParameterError(f"{what} {path}: is a folder, not a file (nor a rosbag2 bag: no metadata.yaml)")
            if not path.is_file():
                raise ParameterError(f"{what} {path}: no such file")
            out.append(str(path))
    return out


def display_name(path: str) -> str:
    """The input's file (or folder) name."""
    return path.rstrip("/").rsplit("/", 1)[-1]


@contextlib.contextmanager
def local_input(path: str) -> Iterator[Path]:
    """A local path of the input: the path itself, or for a URL a temporary copy (file, or a bag folder)
    with the same name, removed on exit."""
    if not is_url(path):
        yield Path(path)
        return
    fs, inner = filesystem(path)
    tmp = Path(tempfile.mkdtemp(prefix="fto-input."))
    try:
        target = tmp / display_name(inner)
        if fs.isdir(inner):
            fs.get(inner.rstrip("/") + "/", str(target), recursive=True)
        else:
            fs.get_file(inner, str(target))
        yield target
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _sha256_file(path: Path, h: Any) -> None:
    """Feed the bytes of ``path`` to ``h`` through one reused buffer (a new 1 MiB ``bytes`` per block would be
    a fresh allocation each time, which the allocator's trim hands back and faults in again)."""
    buf = bytearray(HASH_BLOCK)
    view = memoryview(buf)
    with open(path, "rb", buffering=0) as fh:
        while n := fh.readinto(buf):
            h.update(view[:n])


def input_stamp(path: str, local: Path | None = None) -> InputStamp:
    """Size (bytes) and checksum of an input: the store's ETag/MD5 when it keeps one, else SHA-256 of
    the bytes (a bag folder: of its files' names and bytes). ``local``: a local copy of a URL's bytes
    (:func:`local_input`), hashed instead of reading the store again — same stamp."""
    if is_url(path):
        fs, inner = filesystem(path)
        info = fs.info(inner)
        if info.get("type") != "directory":
            for key in ("ETag", "etag", "md5Hash", "crc32c"):
                if info.get(key):
                    return InputStamp(int(info.get("size") or 0), f"{key.lower()}:{str(info[key]).strip(chr(34))}")
            if local is not None:
                return input_stamp(str(local))
            h = hashlib.sha256()
            with fs.open(inner, "rb") as fh:
                while block := fh.read(HASH_BLOCK):
                    h.update(block)
            return InputStamp(int(info.get("size") or 0), f"sha256:{h.hexdigest()}")
        if local is not None:
            return input_stamp(str(local))
        with local_input(path) as copy:
            return input_stamp(str(copy))
    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        size = 0
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            h.update(str(f.relative_to(p)).encode() + b"\0")
            _sha256_file(f, h)
            size += f.stat().st_size
        return InputStamp(size, f"sha256:{h.hexdigest()}")
    _sha256_file(p, h)
    return InputStamp(p.stat().st_size, f"sha256:{h.hexdigest()}")


def input_size(path: str) -> int | None:
    """The input's size in bytes as :func:`input_stamp` counts it (a bag folder: its files'), None where it
    cannot be known cheaply (a URL: the store's stamp decides)."""
    if is_url(path):
        return None
    p = Path(path)
    try:
        if p.is_dir():
            return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
        return p.stat().st_size
    except OSError:
        return None


def input_stamp_in_thread(path: str, local: Path, thread: bool = True) -> Callable[[], InputStamp]:
    """Start :func:`input_stamp` of ``path`` in a thread (hashlib releases the GIL: the SHA-256 of a 100 MB
    log, ~0.4 s, runs beside its read); the function returned waits for it and returns it or raises its
    error. ``local`` is the path the read opens (:func:`local_input`): a URL's bytes are hashed from it, as
    a store's file object may not be read from two threads at once (``memory://`` hands both the same
    one). ``thread`` False (a batch worker, whose other cores the other workers use): no thread, the stamp
    is computed in the caller's thread when the function returned is called."""
    if not thread:
        return functools.partial(input_stamp, path, local if is_url(path) else None)
    outcome: list[Any] = []

    def work() -> None:
        try:
            outcome.append(input_stamp(path, local if is_url(path) else None))
        except BaseException as exc:  # handed to the caller of the function returned
            outcome.append(exc)

    worker = threading.Thread(target=work, name="fto-input-stamp", daemon=True)
    worker.start()

    def result() -> InputStamp:
        worker.join()
        if isinstance(outcome[0], BaseException):
            raise outcome[0]
        return outcome[0]  # type: ignore[no-any-return]

    return result


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def replace_dir(tmp: Path, final: Path) -> None:
    """Put the finished folder ``tmp`` at ``final`` (an old ``final`` is removed after the swap)."""
    old: Path | None = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}")
        os.replace(final, old)
    try:
        os.replace(tmp, final)
    except OSError:
        if old is not None:
            os.replace(old, final)  # put the previous results back: old or new, never neither
        raise
    if old is not None:
        if old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink(missing_ok=True)  # a file of the folder's name was in the way


class OutputRoot:
    """The ``--out`` folder: a local path or a URL."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.url = os.fspath(root)
        self.local: Path | None = None
        self.fs: Any = None
        self.path = ""
        if protocol(self.url) in (None, "file"):
            self.local = Path(self.url.split("://", 1)[1] if is_url(self.url) else self.url)
        else:
            self.fs, self.path = filesystem(self.url)
            self.path = self.path.rstrip("/")

    @property
    def process_local(self) -> bool:
        """Whether only this process sees the outputs (``memory://``)."""
        return protocol(self.url) in PROCESS_LOCAL

    def display(self, name: str = "") -> str:
        """The output (folder) ``name`` as the user would write it."""
        if self.local is not None:
            return str(self.local / name) if name else str(self.local)
        return f"{self.url.rstrip('/')}/{name}" if name else self.url

    def _remote(self, rel: str) -> str:
        return f"{self.path}/{rel}" if self.path else rel

    def prepare(self) -> None:
        """Create the root folder (locally; stores create prefixes on write)."""
        if self.local is not None:
            if self.local.exists() and not self.local.is_dir():
                raise ParameterError(f"--out {self.local}: exists and is not a folder; choose another path")
            try:
                self.local.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ParameterError(f"--out {self.local}: cannot create the folder ({exc.strerror})") from None
        else:
            self.fs.makedirs(self.path, exist_ok=True)

    def staging(self, name: str) -> Path:
        """A new empty local folder to build ``name`` in (beside its final place when local, so the rename
        is atomic)."""
        if self.local is not None:
            final = self.local / name
            final.parent.mkdir(parents=True, exist_ok=True)
            return Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
        return Path(tempfile.mkdtemp(prefix=f"fto-out.{name}."))

    def publish(self, tmp: Path, name: str, last: str = "summary.json") -> None:
        """Make the finished folder ``tmp`` the output ``name`` (``tmp`` is gone afterwards)."""
        if self.local is not None:
            os.chmod(tmp, 0o777 & ~_umask())
            replace_dir(tmp, self.local / name)
            return
        try:
            prefix = self._remote(name)
            marker = f"{prefix}/{last}"
            if self.fs.exists(marker):
                self.fs.rm_file(marker)  # from here on the old folder no longer counts as complete
            files = sorted(p for p in tmp.iterdir() if p.is_file())
            for f in files:
                if f.name != last:
                    self.fs.put_file(str(f), f"{prefix}/{f.name}")
            keep = {f.name for f in files}
            if self.fs.exists(prefix):
                for old in self.fs.ls(prefix, detail=False):
                    if display_name(old) not in keep:
                        self.fs.rm(old, recursive=True)
            self.fs.put_file(str(tmp / last), marker)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def read_text(self, rel: str) -> str | None:
        """The text of ``rel`` under the root, None when it is not there."""
        try:
            if self.local is not None:
                return (self.local / rel).read_text("utf-8")
            with self.fs.open(self._remote(rel), "rb") as fh:
                return fh.read().decode("utf-8")
        except (FileNotFoundError, NotADirectoryError):
            return None

    def open_binary(self, rel: str) -> Any:
        """``rel`` under the root, opened for reading bytes."""
        if self.local is not None:
            return open(self.local / rel, "rb")
        return self.fs.open(self._remote(rel), "rb")

    def exists(self, rel: str) -> bool:
        """Whether ``rel`` is there."""
        if self.local is not None:
            return (self.local / rel).exists()
        return bool(self.fs.exists(self._remote(rel)))

    def write_bytes(self, rel: str, data: bytes) -> None:
        """Write one file under the root atomically (local: temporary name + rename; a store's single
        object upload is atomic by itself)."""
        if self.local is not None:
            from ..atomic import atomic_path

            with atomic_path(self.local / rel) as tmp:
                tmp.write_bytes(data)
        else:
            self.fs.pipe_file(self._remote(rel), data)

    def write_text(self, rel: str, text: str) -> None:
        """Write one UTF-8 text file under the root atomically."""
        if self.local is not None:
            write_text_atomic(self.local / rel, text)
        else:
            self.write_bytes(rel, text.encode("utf-8"))

    def completed(self, name: str, stamp: InputStamp | Callable[[], InputStamp], fingerprint: str,
                  size: int | None = None) -> LogSummary | None:
        """The summary of output ``name`` when it is complete (summary.json there, every file it lists
        there) and was made from this input (same size and checksum) with these options; else None.

        ``stamp`` may be a function giving it (e.g. ``lambda: input_stamp(path)``): called only once
        everything else matches — the output there, the options, ``size`` (the input's bytes, when known:
        a log of another size cannot match) — so a log never analysed before is not hashed here (it is
        hashed anyway while it is analysed)."""
        text = self.read_text(f"{name}/summary.json")
        if text is None:
            return None
        try:
            summary = LogSummary.from_json(text)
        except (ValueError, TypeError, KeyError):
            return None
        if summary.input is None or summary.options_fingerprint != fingerprint:
            return None
        if size is not None and summary.input.size != size:
            return None
        if not all(self.exists(f"{name}/{f}") for f in summary.outputs):
            return None
        if summary.input != (stamp() if callable(stamp) else stamp):
            return None
        return summary

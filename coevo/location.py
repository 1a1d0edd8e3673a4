"""Where outputs live: a local folder or a pyarrow filesystem URI (``s3://bucket/prefix``).

Files are written so that readers never see half of one. On a local disk a file is written to a dot-named temporary
file beside it and renamed over the target (pyarrow and pandas skip dot-named files, and a crash leaves at most a
stray dot-file). On object storage a file is one PUT, which appears whole or not at all. Either way a fixed name per
unit of work makes a redone unit replace its file. S3 takes its endpoint and credentials from the usual AWS
variables (``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_DEFAULT_REGION``) or the
URI's query (``?endpoint_override=…``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from coevo.errors import InputError

_SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*://")


def replace_atomically(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on ``.<name>.tmp`` beside the local ``path``, then rename it over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)
    return path


def is_uri(where: str | Path) -> bool:
    """Whether ``where`` names a filesystem by scheme (``s3://…``, ``gs://…``, ``file://…``) rather than a path."""
    return isinstance(where, str) and bool(_SCHEME.match(where))


@dataclass(frozen=True)
class Location:
    """A file or folder on the local disk or on any pyarrow filesystem; ``str()`` gives it as the user wrote it."""

    fs: Any  # pyarrow.fs.FileSystem
    path: str  # the filesystem's own path (bucket/key for S3)
    uri: str

    @classmethod
    def of(cls, where: str | Path | Location) -> Location:
        """``where`` as a location: a path (relative ones as given), or a URI opened with pyarrow."""
        if isinstance(where, Location):
            return where
        import pyarrow.fs as pafs

        if is_uri(where):
            try:
                fs, path = pafs.FileSystem.from_uri(str(where))
            except Exception as err:  # pyarrow raises ArrowInvalid, OSError… for unknown schemes or bad URIs
                raise InputError(f"{where}: not a filesystem URI pyarrow can open ({err})") from None
            return cls(fs, path.rstrip("/"), str(where).split("?", 1)[0].rstrip("/"))
        return cls(pafs.LocalFileSystem(), str(Path(where).absolute()), str(where))

    def __truediv__(self, name: str) -> Location:
        return Location(self.fs, f"{self.path}/{name}", f"{self.uri}/{name}")

    def __str__(self) -> str:
        return self.uri

    @property
    def name(self) -> str:
        """The last component of the path."""
        return PurePosixPath(self.path).name

    @property
    def parent(self) -> Location:
        """The folder holding this file or folder."""
        parent = str(PurePosixPath(self.path).parent)
        return Location(self.fs, parent, self.uri.rsplit("/", 1)[0] if "/" in self.uri else parent)

    @property
    def local(self) -> Path | None:
        """The local path, or None on a remote filesystem."""
        import pyarrow.fs as pafs

        return Path(self.path) if isinstance(self.fs, pafs.LocalFileSystem) else None

    def _type(self) -> Any:
        return self.fs.get_file_info(self.path).type

    def exists(self) -> bool:
        """A file or folder (on object storage: any key below it) is there."""
        import pyarrow.fs as pafs

        return self._type() != pafs.FileType.NotFound

    def is_file(self) -> bool:
        """A file is there."""
        import pyarrow.fs as pafs

        return self._type() == pafs.FileType.File

    def read_bytes(self) -> bytes:
        """The file's contents; a missing file is an :class:`InputError` naming it."""
        try:
            with self.fs.open_input_stream(self.path) as f:
                return f.read()
        except FileNotFoundError:
            raise InputError(f"{self}: no such file") from None
        except OSError as err:
            raise InputError(f"{self}: cannot be read ({err})") from None

    def read_text(self) -> str:
        """The file's contents as UTF-8 text."""
        return self.read_bytes().decode()

    def write_bytes(self, data: bytes) -> Location:
        """Replace the file with ``data`` so no reader sees it half-written (see the module docstring)."""
        local = self.local
        if local is not None:
            local.parent.mkdir(parents=True, exist_ok=True)
            replace_atomically(local, lambda tmp: tmp.write_bytes(data))
        else:
            with self.fs.open_output_stream(self.path) as f:
                f.write(data)
        return self

    def write_text(self, text: str) -> Location:
        """Replace the file with ``text`` (UTF-8), as :meth:`write_bytes`."""
        return self.write_bytes(text.encode())

    def mkdir(self) -> None:
        """Create the folder and its parents (object storage has no folders: nothing to do there)."""
        local = self.local
        if local is not None:
            local.mkdir(parents=True, exist_ok=True)

    def delete(self) -> None:
        """Remove the file."""
        self.fs.delete_file(self.path)

    def files(self, pattern: str = "*") -> list[Location]:
        """Files at any depth below this folder whose path ends like ``pattern`` (``training/*.parquet``), sorted.

        Names starting with ``.`` or ``_`` anywhere below the folder (temporary files, markers) are skipped, as
        pyarrow and pandas skip them.
        """
        import pyarrow.fs as pafs

        selector = pafs.FileSelector(self.path, recursive=True, allow_not_found=True)
        out = []
        for info in self.fs.get_file_info(selector):
            if info.type != pafs.FileType.File:
                continue
            rel = PurePosixPath(info.path).relative_to(self.path)
            if any(part[0] in "._" for part in rel.parts) or not rel.match(pattern):
                continue
            out.append(Location(self.fs, info.path, f"{self.uri}/{rel}"))
        return sorted(out, key=lambda loc: loc.path)

    def copy_to(self, dest: Location) -> None:
        """Copy every file below this folder to the same relative paths below ``dest`` (e.g. disk ↔ S3)."""
        for f in self.files():
            rel = PurePosixPath(f.path).relative_to(self.path)
            (dest / str(rel)).write_bytes(f.read_bytes())


class Staging:
    """A local working copy of a folder on another filesystem, for writers that need a local folder (rsl-rl).

    :meth:`pull` fetches what the folder holds; :meth:`push` makes the folder match the copy: new or changed files
    are uploaded (each one PUT, so each appears whole), checkpoints (``last``) after everything else, so a reader
    that finds a checkpoint also finds the table rows up to it; then files gone from the copy (pruned checkpoints,
    dropped table parts) are deleted there.
    """

    def __init__(self, remote: Location, last: str = "model_*.pt") -> None:
        import tempfile

        self.remote = remote
        self.last = last
        self.local = Path(tempfile.mkdtemp(prefix="coevo-stage-"))
        self._sent: dict[str, tuple[int, int]] = {}  # relative path -> (size, mtime_ns) as last uploaded

    def _stat(self, path: Path) -> tuple[int, int]:
        st = path.stat()
        return st.st_size, st.st_mtime_ns

    def pull(self) -> None:
        """Copy every file of the remote folder into the working copy."""
        for f in self.remote.files():
            rel = str(PurePosixPath(f.path).relative_to(self.remote.path))
            dest = self.local / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(f.read_bytes())
            self._sent[rel] = self._stat(dest)

    def push(self) -> None:
        """Upload what changed here, checkpoints last, then delete there what is gone here."""
        here = {
            str(p.relative_to(self.local)): p
            for p in self.local.rglob("*")
            if p.is_file() and not any(part[0] in "._" for part in p.relative_to(self.local).parts)
        }
        order = sorted(here, key=lambda rel: (PurePosixPath(rel).match(self.last), rel))
        for rel in order:
            stat = self._stat(here[rel])
            if self._sent.get(rel) != stat:
                (self.remote / rel).write_bytes(here[rel].read_bytes())
                self._sent[rel] = stat
        for rel in [r for r in self._sent if r not in here]:
            (self.remote / rel).delete()
            del self._sent[rel]

    def close(self) -> None:
        """Remove the working copy (after a last :meth:`push`)."""
        import shutil

        shutil.rmtree(self.local, ignore_errors=True)

"""Paths the editor's API may read or write: files inside its working directory, nothing else.

A path from the page is relative to the working directory. Absolute paths, ``..`` components and
paths whose real location (symbolic links followed) lies outside the working directory are
refused before anything is read or written.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath, PureWindowsPath

from vinespray.errors import VinesprayError


class PathRefused(VinesprayError):
    """A path points outside the working directory (HTTP 403)."""


def resolve_inside(root: Path, relative: object) -> Path:
    """The real path of ``relative`` (a string, relative to ``root``), checked to lie inside
    ``root``; raises :class:`PathRefused` otherwise and ``VinesprayError`` for a bad value.

    ``root`` must be a resolved directory. The result has every symbolic link resolved, so a
    write to it replaces the file a link points to, not the link.
    """
    if not isinstance(relative, str) or not relative.strip():
        raise VinesprayError(f"path = {relative!r}: expected a file name relative to the folder")
    if "\0" in relative:
        raise PathRefused(f"path = {relative!r}: contains a NUL character")
    posix, windows = PurePosixPath(relative), PureWindowsPath(relative)
    if posix.is_absolute() or windows.is_absolute() or windows.drive or relative.startswith("~"):
        raise PathRefused(f"path = {relative!r}: absolute paths are refused (give it relative)")
    if ".." in posix.parts or ".." in windows.parts:
        raise PathRefused(f"path = {relative!r}: '..' is refused, stay inside the folder")
    real = Path(os.path.realpath(root / relative))
    if real != root and root not in real.parents:
        raise PathRefused(f"path = {relative!r}: leads outside the folder (symbolic link)")
    return real


def relative_name(root: Path, path: Path) -> str:
    """``path`` (inside ``root``) as the page shows it: relative, with forward slashes."""
    return path.relative_to(root).as_posix()


#: row files the open dialog lists
ROW_SUFFIXES = (".yaml", ".yml", ".csv")


def row_files(root: Path, *, limit: int = 500, depth: int = 3) -> list[str]:
    """Row files (by suffix) under ``root``, at most ``depth`` folders deep, hidden folders and
    links out of ``root`` skipped; sorted, at most ``limit``."""
    found: list[str] = []
    for folder, dirs, files in os.walk(root):
        here = Path(folder)
        level = len(here.relative_to(root).parts)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and level < depth)
        for name in sorted(files):
            if name.startswith(".") or Path(name).suffix.lower() not in ROW_SUFFIXES:
                continue
            try:
                real = resolve_inside(root, relative_name(root, here / name))
            except VinesprayError:
                continue
            if real.is_file():
                found.append(relative_name(root, here / name))
            if len(found) >= limit:
                return found
    return found

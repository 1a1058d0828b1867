"""An output folder written whole or not at all: the writing goes to a new temporary folder beside
it, which is renamed to the output folder only once everything is written; on an error (or an
interrupt) the temporary folder is removed, with any parent folder that was made for it."""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from pathlib import Path

from agents.datasets.minari_writer import DATA_FOLDER

MARKER = Path(DATA_FOLDER) / "metadata.json"
"""The file, inside a dataset folder, that tells a folder ``--overwrite`` may replace."""


def check_target(out: Path, overwrite: bool) -> None:
    """ValueError naming ``out`` where it cannot be written: it exists and ``overwrite`` is off, or
    it exists and is not a folder that is empty or holds a dataset (``data/metadata.json``), which
    ``overwrite`` does not replace."""
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return
    if not overwrite:
        raise ValueError(f"--out {str(out)!r} exists (pass --overwrite to replace it)")
    if out.is_symlink() or not out.is_dir() or not ((out / MARKER).is_file() or not any(out.iterdir())):
        raise ValueError(f"--out {str(out)!r} exists and is not a dataset folder (no {MARKER.as_posix()}): "
                         "--overwrite replaces only a dataset or an empty folder")


def _missing_parents(out: Path) -> list[Path]:
    """The parent folders of ``out`` that do not exist, deepest first."""
    return [p for p in out.absolute().parents if not p.exists()]


def _new_sibling(out: Path, suffix: str) -> Path:
    """A new empty folder ``.NAME.XXXXXXXX.SUFFIX`` beside ``out`` (made with the permissions of
    any new folder, the umask's)."""
    while True:
        folder = out.parent / f".{out.name}.{secrets.token_hex(4)}.{suffix}"
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder


def _replace(staged: Path, out: Path) -> None:
    """Rename ``staged`` to ``out``; an ``out`` already there is moved aside first and removed
    after, or put back where the rename fails."""
    if not out.exists():
        os.replace(staged, out)
        return
    aside = _new_sibling(out, "old")
    os.replace(out, aside / out.name)
    try:
        os.replace(staged, out)
    except BaseException:
        os.replace(aside / out.name, out)
        raise
    finally:
        shutil.rmtree(aside, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(out: Path, overwrite: bool = False):
    """A new empty folder beside ``out`` (``.NAME.XXXXXXXX.partial``) to write into; when the ``with``
    block ends without an error it becomes ``out`` (replacing one there, as :func:`check_target`
    allows); with an error it is removed, with the parent folders of ``out`` made for it."""
    out = Path(out)
    check_target(out, overwrite)
    made = _missing_parents(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staged = None
    try:
        staged = _new_sibling(out, "partial")
        yield staged
        check_target(out, overwrite)  # nothing else took the name meanwhile
        _replace(staged, out)
    except BaseException:
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)
        for folder in made:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


__all__ = ["MARKER", "check_target", "staged_folder"]

"""The tracked text files speak of the project, not of how it was worked on.

Every file ``git ls-files`` lists (source, docs, configs, ``results/*.md``, ``.ci/run``, ...) is read
as text and searched, line by line and case-insensitively, for words that only make sense to whoever
did the work: numbered work stages, work periods, one-off experiments, numbered tickets, the
assignment text and rounds of review fixes.  A hit fails the test with ``file:line`` and the text
that matched.

The patterns are written with character classes (``s[e]ssion``) so that this file's own source does
not match them; it is scanned like every other file.  The word for a work period is allowed in its
technical sense (a pytest fixture's scope) only through the exact phrases in ``ALLOWED``.
"""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Never text: skipped by name.  Everything else is read if it is small enough and decodes as UTF-8.
BINARY_SUFFIXES = {".zip", ".png", ".gif", ".jpg", ".jpeg", ".mp4", ".npz", ".npy", ".pkl", ".pt", ".pdf"}
MAX_BYTES = 2_000_000  # the largest committed result file is about 1 MB; larger ones are data, not prose

PATTERNS = [
    re.compile(p, re.IGNORECASE)
    for p in (
        r"\bst[o]ps?[ \t-]+\d+",       # a numbered work stage
        r"\bs[e]ssions?[ \t-]+\d+",    # a numbered work period
        r"\bs[e]ssions?\b",            # a work period (technical uses go through ALLOWED)
        r"\bthr[o]w-?away\b",          # a one-off experiment
        r"\biss[u]es?[ \t]+#?\d+",     # a numbered ticket
        r"\bth[e][ \t]+brief\b",       # the assignment text
        r"\brevi[e]w[ \t]+mends?\b",   # a round of review fixes
    )
]

# Exact technical phrases in which the word for a work period is not one.  Each is cut out of a line
# before the patterns are searched, so the rest of the line is still checked.
ALLOWED = [
    re.compile(p, re.IGNORECASE)
    for p in (
        r"""scope\s*=\s*["']s[e]ssion["']""",   # pytest fixture scope
    )
]


def tracked_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout (or git is not installed): no tracked files to list")
    names = [n for n in out.decode("utf-8", "surrogateescape").split("\0") if n]
    if not names:
        pytest.skip("git lists no tracked files")
    this_file = Path(__file__).resolve().relative_to(ROOT).as_posix()
    if this_file not in names:  # scanned even before it is committed
        names.append(this_file)
    return names


def text_lines(path):
    """The file's lines, or None where it is not a small regular UTF-8 text file."""
    if path.suffix.lower() in BINARY_SUFFIXES or path.is_symlink() or not path.is_file():
        return None
    if path.stat().st_size > MAX_BYTES:
        return None
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        return None


def hits_in_line(line):
    for allowed in ALLOWED:
        line = allowed.sub(lambda m: " " * len(m.group(0)), line)
    return [m.group(0) for pattern in PATTERNS for m in pattern.finditer(line)]


def test_patterns_catch_what_they_are_for():
    # The samples are put together at run time so that this file's source holds none of them.
    caught = ["st" + "op 9", "St" + "ops 3", "se" + "ssion 2", "a se" + "ssion", "thr" + "owaway",
              "is" + "sue 6", "is" + "sue #12", "the " + "brief", "Review " + "mends"]
    for sample in caught:
        assert hits_in_line(f"x {sample} y"), sample
    kept = ["@pytest.fixture(scope=" + '"se' + 'ssion")', "scope='se" + "ssion'", "nonstop 9",
            "the servo stops", "a tissue 6", "brief pulses", "reviewed"]
    for sample in kept:
        assert not hits_in_line(f"x {sample} y"), sample


def test_no_development_process_words_in_tracked_files():
    found = []
    scanned = 0
    for name in tracked_files():
        lines = text_lines(ROOT / name)
        if lines is None:
            continue
        scanned += 1
        for number, line in enumerate(lines, 1):
            for text in hits_in_line(line):
                found.append(f"{name}:{number}: {text!r} in: {line.strip()[:160]}")
    assert scanned, "no tracked text file was read"
    if found:
        pytest.fail(f"{len(found)} words about how the work went, not about the project:\n" + "\n".join(found),
                    pytrace=False)

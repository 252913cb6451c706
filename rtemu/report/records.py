"""Reading a run's records back, whatever state the run left them in, and preparing a run
directory: file names, the reused-directory rule, summary.json, misses.jsonl, jobs.csv and
trace.json readers that accept what a killed run leaves (a cut last record is ignored, with a
note) and name the file and line of anything else that is damaged.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rtemu.errors import DataFileError, InputError, TruncatedRecord

JOBS_HEADER = "cycle,node,task,joint,release_ns,start_ns,finish_ns,mul,add,div,cost_ns"
SUMMARY = "summary.json"
MISSES = "misses.jsonl"
JOBS = "jobs.csv"
TRACE = "trace.json"
#: the files a run writes whatever its scenario says (the frame log's name is the scenario's,
#: recorded in summary.json as ``frame_log``), and what ``rtemu report`` adds
RUN_FILES = (SUMMARY, SUMMARY + ".tmp", MISSES, JOBS, TRACE)
REPORT_FILES = re.compile(r"report(_[a-z_]+)?\.(html|png)\Z")
FRAME_LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def safe_file_name(name: str, *, fallback: str = "scenario", limit: int = 100) -> str:
    """``name`` as one safe file name: characters other than letters, digits and ``._+-``
    become ``_``, leading dots and dashes go (no ``..``, no hidden or option-like names, no
    separators, so never a path), at most ``limit`` characters; ``fallback`` if nothing is
    left."""
    safe = _UNSAFE.sub("_", str(name)).lstrip(".-_")[:limit].rstrip("._")
    return safe or fallback


def note(text: str) -> None:
    """A note about a record that was read past (a :class:`TruncatedRecord` warning; the
    command line prints it as one ``note:`` line)."""
    warnings.warn(text, TruncatedRecord, stacklevel=3)


def _previous_frame_log(out: Path) -> set[str]:
    # the frame log a previous run there named, read off its summary (any state)
    try:
        name = json.loads((out / SUMMARY).read_text(encoding="utf-8")).get("frame_log")
    except (OSError, ValueError, AttributeError):
        return set()
    ok = isinstance(name, str) and Path(name).name == name and Path(name).suffix in \
        FRAME_LOG_SUFFIXES
    return {name} if ok else set()


def rtemu_files(out: Path) -> tuple[list[Path], list[Path]]:
    """The files in run directory ``out`` that rtemu wrote (a run's, a report's) and the
    others (anything else, directories included)."""
    ours, others = [], []
    logs = _previous_frame_log(out) | {"frames" + s for s in FRAME_LOG_SUFFIXES}
    for p in sorted(Path(out).iterdir()):
        if p.is_file() and (p.name in RUN_FILES or p.name in logs
                            or REPORT_FILES.match(p.name)):
            ours.append(p)
        else:
            others.append(p)
    return ours, others


def prepare_run_dir(out: Path, *, force: bool = False, where: str = "--out") -> list[Path]:
    """Make ``out`` ready for a new run; return the previous run's files it removed.

    A run directory that is reused is emptied of rtemu's own files first, so a report never
    mixes two runs. A directory that also holds files rtemu did not write is refused (it is
    likely not a run directory) unless ``force``; even then only rtemu's files are removed.

    Raises
    ------
    InputError
        ``out`` is a file, or holds other files and ``force`` is false.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{where}: expected a directory, found the file {str(out)!r}")
    if not out.exists():
        out.mkdir(parents=True)
        return []
    ours, others = rtemu_files(out)
    if others and not force:
        shown = ", ".join(p.name for p in others[:3]) + (", ..." if len(others) > 3 else "")
        raise InputError(
            f"{where}: expected a new or previous run directory, found {str(out)!r} holding "
            f"{len(others)} file(s) rtemu did not write ({shown}); choose another --out, or "
            "pass --force to write there anyway (only rtemu's own files are replaced)")
    for p in ours:
        p.unlink()
    return ours


# --- readers --------------------------------------------------------------------------------


def complete_lines(path: Path, *, what: str = "record") -> Iterator[tuple[int, str]]:
    """The lines of text file ``path`` with their numbers (from 1), each without its line end;
    a last line without one is a record the writer was cut off in: it is left out, with a
    note. Undecodable bytes are an error naming the line."""
    with open(path, "rb") as f:
        for n, raw in enumerate(f, 1):
            if not raw.endswith(b"\n"):
                if raw.strip():
                    note(f"{path}: line {n}: the last {what} is cut off (no line end; the "
                         "writer was stopped mid-record): ignored")
                return
            try:
                yield n, raw.decode("utf-8").rstrip("\r\n")
            except UnicodeDecodeError as exc:
                raise DataFileError(f"{path}: line {n}: expected UTF-8 text, found "
                                    f"{raw[exc.start:exc.start + 8]!r}") from None


def read_summary(run_dir: Path) -> dict[str, Any]:
    """Read summary.json of a run directory (a clear error when missing or damaged)."""
    path = Path(run_dir) / SUMMARY
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise DataFileError(f"RUN_DIR: expected a run directory holding summary.json, found "
                            f"{str(run_dir)!r} with no summary.json") from None
    except IsADirectoryError:
        raise DataFileError(f"{path}: expected a file, found a directory") from None
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{path}: expected UTF-8 JSON, found bytes "
                            f"{exc.object[exc.start:exc.start + 8]!r}") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise DataFileError(f"{path}: expected a JSON object, found {type(data).__name__}")
    return data


#: a miss record's keys (rtemu.engine.monitor.Miss.as_dict): required, and may be null
_MISS_KEYS = {"cycle": int, "node": str, "task": str, "cause": str, "release_ns": int,
              "deadline_ns": int}
_MISS_NULLABLE = ("joint", "lateness_ns", "finish_ns")


def read_misses(run_dir: Path) -> list[dict[str, Any]]:
    """Read misses.jsonl of a run directory; a damaged line is an error naming it, a cut
    last line (a killed run) is ignored with a note."""
    path = Path(run_dir) / MISSES
    if not path.is_file():
        raise DataFileError(f"RUN_DIR: expected a run directory holding misses.jsonl, found "
                            f"{str(run_dir)!r} with no misses.jsonl")
    return [rec for n, line in complete_lines(path, what="miss record") if line.strip()
            for rec in (miss_record(path, n, line),)]


def miss_record(path: Path, n: int, line: str) -> dict[str, Any]:
    """Line ``n`` of misses.jsonl ``path`` as a miss record; a damaged or mistyped record is
    an error naming the file, the line and the key."""
    try:
        rec = json.loads(line)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: line {n}: not valid JSON ({exc.msg})") from None
    if not isinstance(rec, dict):
        raise DataFileError(f"{path}: line {n}: expected a JSON object, found "
                            f"{type(rec).__name__}")
    for key, kind in _MISS_KEYS.items():
        value = rec.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise DataFileError(f"{path}: line {n}: {key}: expected {kind.__name__}, "
                                f"found {value!r}")
    for key in _MISS_NULLABLE:
        if key not in rec:
            raise DataFileError(f"{path}: line {n}: {key}: expected an integer or null, "
                                "found no such key")
        value = rec[key]
        if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
            raise DataFileError(f"{path}: line {n}: {key}: expected an integer or null, "
                                f"found {value!r}")
    return rec


def read_trace(path: Path) -> Any:
    """A Chrome trace (JSON object or array form). The array form may lack its closing
    bracket (an interrupted run; Perfetto accepts that too) and, after a kill, may end in a
    cut event: every whole event is read and the cut one ignored with a note. Damage
    elsewhere is an error naming the line."""
    path = Path(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise DataFileError(f"{path}: line {line}: expected UTF-8 text") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        first = exc
    body = text.rstrip()
    if body.startswith("["):
        # the writer puts one event per line, each after ",\n": an unclosed array is whole up
        # to its last line end; a cut event is what follows it
        for cut, candidate in ((False, body), (True, body[:body.rfind("\n")])):
            candidate = candidate.rstrip().rstrip(",")
            if not candidate:
                continue
            try:
                doc = json.loads(candidate + "]")
            except json.JSONDecodeError:
                continue
            if cut:
                note(f"{path}: line {body.count(chr(10)) + 1}: the last trace event is cut "
                     "off (the writer was stopped mid-record): ignored")
            return doc
    raise DataFileError(f"{path}: line {first.lineno}: not valid JSON ({first.msg})") from None

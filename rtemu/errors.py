"""The exception hierarchy: one base, narrow subclasses that also inherit the built-in."""

from __future__ import annotations


class RtemuError(Exception):
    """Base of every error rtemu raises on purpose."""


class InputError(RtemuError, ValueError):
    """A function argument or data set is malformed (names the argument and the value)."""


class DataFileError(InputError):
    """A data file (CSV, log, trajectory) is missing, unreadable or lacks a needed column."""


class ScenarioError(InputError):
    """A scenario file is invalid: the message names the file, the key path, expected and found."""


class DbcError(InputError):
    """The frame database is missing, malformed or lacks a message the emulator needs."""


class BusError(RtemuError, OSError):
    """The emulated medium or a mirror bus failed (unknown channel, closed bus, mirror start)."""


class RunInterrupted(RtemuError, KeyboardInterrupt):
    """A run was stopped before its end; its logs are flushed and its summary marked incomplete."""


class RtemuWarning(UserWarning):
    """Base of the notes rtemu gives without stopping (the command line prints one line)."""


class TruncatedRecord(RtemuWarning):
    """A log's last record was cut off (a killed run) and was ignored."""

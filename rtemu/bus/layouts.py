"""Built-in frame sets of the emulated computer (3 joints, or 6 joints two per board) taken
from the frame database, and the frame database's conventions (which messages a run sends, how
often). The end-to-end chain bounds are the offset-aware analysis' (rtemu.engine.analysis).
"""

from __future__ import annotations

from pathlib import Path

from rtemu.bus.rta import RtaFrame
from rtemu.errors import InputError, ScenarioError

#: Period (in cycles) of the board status frames and of the heartbeats.
STATUS_EVERY = 10
HEARTBEAT_EVERY = 100
#: CANopen-style heartbeat state "operational".
HB_OPERATIONAL = 5
#: CANopen-style heartbeat state "stopped" (the plant with a joint braked by its watchdog).
HB_STOPPED = 4


def encoder_message(joint: int) -> str:
    """Name of the frame carrying the encoder of ``joint``."""
    return "ENC_A" if joint <= 3 else "ENC_B"


def needed_messages(joints: tuple[int, ...], n_boards: int) -> list[tuple[str, int]]:
    """Every message a run with these active ``joints`` and ``n_boards`` DSP boards sends, with
    its period in cycles, in identifier-independent order."""
    boards = range(1, n_boards + 1)
    out = [("SYNC", 1)]
    out += [(n, 1) for n in sorted({encoder_message(j) for j in joints})]
    out += [(f"VOLT_J{j}", 1) for j in joints] + [(f"SP_J{j}", 1) for j in joints]
    out += [(f"STATUS_DSP{i}", STATUS_EVERY) for i in boards]
    out += [("HB_HOST", HEARTBEAT_EVERY), ("HB_PLANT", HEARTBEAT_EVERY)]
    out += [(f"HB_DSP{i}", HEARTBEAT_EVERY) for i in boards]
    return out


def check_dbc(dbc: str | Path, joints: tuple[int, ...], n_boards: int, *, where: str) -> None:
    """The frame database ``dbc`` loads and defines every message a run of ``joints`` on
    ``n_boards`` boards needs; else a :class:`~rtemu.errors.ScenarioError` naming ``where``."""
    from rtemu.bus.codec import load_dbc

    try:
        db = load_dbc(dbc)
    except ValueError as exc:
        raise ScenarioError(f"{where}: expected a valid frame database, found "
                            f"{str(dbc)!r} ({exc})") from None
    have = {m.name for m in db.messages}
    missing = [n for n, _ in needed_messages(joints, n_boards) if n not in have]
    if missing:
        raise ScenarioError(
            f"{where}: expected a frame database defining {', '.join(missing)} "
            f"(needed by joints {list(joints)} and {n_boards} boards), "
            f"found {str(dbc)!r} without them"
        )


_HEARTBEATS = ["HB_HOST", "HB_PLANT", "HB_DSP1", "HB_DSP2", "HB_DSP3"]
_STATUS = ["STATUS_DSP1", "STATUS_DSP2", "STATUS_DSP3"]
def _joint_messages(n_joints: int) -> list[str]:
    enc = ["ENC_A"] if n_joints <= 3 else ["ENC_A", "ENC_B"]
    volt = [f"VOLT_J{j}" for j in range(1, n_joints + 1)]
    sp = [f"SP_J{j}" for j in range(1, n_joints + 1)]
    return ["SYNC", *enc, *volt, *sp, *_STATUS, *_HEARTBEATS]


LAYOUTS: dict[str, list[str]] = {"3joint": _joint_messages(3), "6joint": _joint_messages(6)}


def layout_frames(layout: str, dbc_path: str | Path | None = None) -> list[RtaFrame]:
    """The periodic frame set of a built-in layout, from the DBC (identifier, length and
    ``GenMsgCycleTime`` as the period; deadline = period, no jitter)."""
    if layout not in LAYOUTS:
        raise InputError(f"layout: expected one of {sorted(LAYOUTS)}, found {layout!r}")
    from rtemu.bus.codec import load_dbc

    db = load_dbc(dbc_path)
    frames = []
    for name in LAYOUTS[layout]:
        msg = db.get_message_by_name(name)
        if not msg.cycle_time:
            raise InputError(f"{name}: the DBC gives no GenMsgCycleTime")
        frames.append(RtaFrame(name, msg.frame_id, msg.length, int(msg.cycle_time) * 1_000_000,
                               extended=msg.is_extended_frame))
    return frames

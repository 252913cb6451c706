"""Node placement and the bridge: which nodes a run hosts, and the one edge between the emulated
medium and a real python-can bus that reaches the others.

Placement is data resolved once at start (:func:`resolve_placement`); the node classes never
see it. The :class:`Bridge` puts every frame a local node sends onto the real bus at the
instant its emulated transmission ends, and hands every frame from the real bus to the run,
which delivers it on the medium at its wall arrival instant (no arbitration there: it already
crossed a real bus).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import can

from rtemu.engine.rt import Lateness
from rtemu.errors import InputError

PLANT = "plant"


@dataclass(frozen=True, slots=True)
class Placement:
    """Which of a scenario's nodes this process hosts.

    Attributes
    ----------
    local : tuple of str
        Nodes run here (``plant``, the host's name, the boards' names), in scenario order.
    external : tuple of str
        Nodes reached over the real bus.
    """

    local: tuple[str, ...]
    external: tuple[str, ...]

    def hosts(self, name: str) -> bool:
        """True when node ``name`` runs in this process."""
        return name in self.local

    @property
    def live_only(self) -> bool:
        """True when some node is external (the run needs a real bus and the wall clock)."""
        return bool(self.external)


def node_names(scenario) -> tuple[str, ...]:
    """Every node of ``scenario``: ``plant``, then the host and the boards."""
    return (PLANT, *(n.name for n in scenario.nodes))


def resolve_placement(scenario, external: Iterable[str] = ()) -> Placement:
    """The placement of a run of ``scenario`` with ``external`` nodes elsewhere.

    Raises
    ------
    InputError
        When ``external`` names a node the scenario lacks, or every node.
    """
    names = node_names(scenario)
    ext = []
    for name in external:
        name = name.strip()
        if name not in names:
            raise InputError(f"--external: expected node names of scenario {scenario.name} "
                             f"({', '.join(names)}), found {name!r}")
        if name not in ext:
            ext.append(name)
    if len(ext) == len(names):
        raise InputError(f"--external: expected at least one node left to run here, found "
                         f"every node of {scenario.name} external ({', '.join(names)})")
    return Placement(tuple(n for n in names if n not in ext), tuple(n for n in names if n in ext))


class _Edge:
    """The sender of the frames that came in from the real bus, as the medium sees it."""

    __slots__ = ("node_name",)

    def __init__(self, name: str) -> None:
        self.node_name = name


class Bridge:
    """The edge between an emulated :class:`~rtemu.bus.Medium` and a real python-can bus.

    Parameters
    ----------
    medium : Medium
        The run's emulated medium.
    bus : can.BusABC
        The real bus (opened by the caller, shut down by :meth:`close`).
    wall_of : callable
        ``wall_of(t_ns)``: the ``time.monotonic_ns`` instant of an emulated instant (the live
        environment's), against which a frame's send is judged.
    name : str
        Sender name of the frames that come in (frames.log, statistics).
    on_sent : callable, optional
        ``on_sent(msg, end_ns)`` after each local frame went onto the real bus.
    forward : set of int, optional
        Identifiers (standard) of the frames that cross to the real bus: those an external
        node receives (:func:`crossing_ids`); every frame when None.

    Attributes
    ----------
    sent, failed, received : int
        Frames put on the real bus, sends that failed, frames taken in.
    send_lateness : Lateness
        Wall lateness of each send against the end of its emulated transmission.
    """

    def __init__(self, medium, bus: can.BusABC, *, wall_of: Callable[[int], int],
                 name: str = "external", on_sent: Callable[[can.Message, int], None] | None = None,
                 forward: set[int] | None = None) -> None:
        self.medium = medium
        self.bus = bus
        self.edge = _Edge(name)
        self._wall_of = wall_of
        self._on_sent = on_sent
        self._forward = forward
        self.kept = 0  # local frames no external node receives: they stay on the medium
        self.sent = 0
        self.failed = 0
        self.received = 0
        self.first_error: str | None = None
        self.send_lateness = Lateness()
        self._closed = False
        medium.add_tap(self._out)

    def _out(self, msg, sender, queued, start, end, attempts, dropped) -> None:
        # a frame finished on the medium (now = its end): local ones go out at once
        if dropped or sender == self.edge.node_name or self._closed:
            return
        if not self._crosses(msg):
            self.kept += 1
            return
        self.send_lateness.add(time.monotonic_ns() - self._wall_of(end))
        try:
            # never wait: a member that does not take frames must not hold the run back
            self.bus.send(msg, timeout=0)
            self.sent += 1
        except can.CanError as exc:  # counted and reported, never raised into the run
            self.failed += 1
            if self.first_error is None:
                self.first_error = str(exc)
            return
        if self._on_sent is not None:
            self._on_sent(msg, end)

    def next_goes_out(self) -> bool:
        """Whether the medium's next frame to complete crosses to the real bus (then its end
        must be on time in wall terms)."""
        msg = self.medium.next_frame()
        return msg is not None and self._crosses(msg)

    def _crosses(self, msg) -> bool:
        # an external node receives it (every extended frame, and every frame with no list)
        forward = self._forward
        return forward is None or msg.is_extended_id or msg.arbitration_id in forward

    def recv(self, timeout: float | None) -> can.Message | None:
        """The next frame from the real bus, waiting up to ``timeout`` s (the live
        environment's inbox)."""
        msg = self.bus.recv(timeout)
        if msg is not None:
            self.received += 1
        return msg

    def deliver(self, msg: can.Message, t_ns: int) -> None:
        """Put a frame from the real bus on the medium at emulated instant ``t_ns``."""
        self.medium.deliver_external(msg, self.edge, t_ns)

    def stats(self) -> dict[str, object]:
        """Counts and send lateness, for the summary's ``live`` block."""
        return {"frames_out": self.sent, "frames_kept_local": self.kept,
                "frames_in": self.received,
                "send_failures": self.failed, "first_send_error": self.first_error,
                "send_lateness_ns": self.send_lateness.as_dict()}

    def close(self) -> None:
        """Shut the real bus down; safe to call twice."""
        if not self._closed:
            self._closed = True
            self.bus.shutdown()


def dbc_node(scenario, name: str) -> str:
    """The frame database's name of node ``name``: PLANT, HOST, DSP<i> for the i-th board."""
    if name == PLANT:
        return "PLANT"
    if name == scenario.host.name:
        return "HOST"
    return f"DSP{[b.name for b in scenario.boards].index(name) + 1}"


def crossing_ids(scenario, db, external: Iterable[str]) -> set[int]:
    """Identifiers of the messages that an ``external`` node receives, per the frame
    database (``db``, a cantools database): what a live run puts on the real bus. The rest is
    traffic between local nodes, which stays on the emulated medium as it would stay on the
    controller's own backplane (a scenario's ``bus.mirror`` copies all of it)."""
    ext = {dbc_node(scenario, n) for n in external}
    out = set()
    for m in db.messages:
        receivers = set(m.receivers) | {r for sig in m.signals for r in sig.receivers}
        if receivers & ext or not receivers:
            out.add(m.frame_id)
    return out

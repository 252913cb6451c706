"""Real python-can buses named by one spec, ``INTERFACE:CHANNEL`` (``socketcan:vcan0``,
``unixcan:/tmp/can0``, ``virtual:foo``), or by python-can's own configuration when none is
given (``~/.canrc``, ``CAN_INTERFACE`` / ``CAN_CHANNEL``)."""

from __future__ import annotations

from dataclasses import dataclass

import can

from rtemu.errors import BusError

#: How the spec is written, for error messages and ``--help``.
SPEC_FORM = "INTERFACE:CHANNEL (e.g. socketcan:vcan0, unixcan:/tmp/can0, virtual:foo)"


@dataclass(frozen=True, slots=True)
class BusAddress:
    """Where a real bus is: a python-can interface and its channel.

    Attributes
    ----------
    interface : str
        python-can interface name (``socketcan``, ``unixcan``, ``virtual``, ...).
    channel : object
        Its channel (``vcan0``, a directory, a name); None lets the interface choose.
    source : str
        What named it (``--bus 'socketcan:vcan0'``, ``python-can configuration``), for errors.
    options : tuple of (str, object)
        Further bus arguments python-can's configuration gave (``bitrate``, ``fd``, ...).
    """

    interface: str
    channel: object
    source: str
    options: tuple[tuple[str, object], ...] = ()

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}"


def known_interfaces() -> list[str]:
    """Every python-can interface name this installation knows (entry points included)."""
    return sorted(can.interfaces.VALID_INTERFACES)


def check_interface(interface: str, source: str) -> None:
    """Raise a :class:`BusError` naming ``source`` unless python-can knows ``interface``."""
    if interface not in can.interfaces.VALID_INTERFACES:
        raise BusError(f"{source}: cannot open: unknown python-can interface {interface!r} "
                       f"(known: {', '.join(known_interfaces())})")


def parse_bus(spec: str, what: str = "--bus") -> BusAddress:
    """Parse ``INTERFACE:CHANNEL``; the channel is everything after the first ``:``.

    Parameters
    ----------
    spec : str
        The spec as the user wrote it.
    what : str
        Where it came from (``--bus``, ``bus.mirror`` of a scenario), named in errors.

    Raises
    ------
    BusError
        The spec is malformed or names an interface python-can does not know.
    """
    source = f"{what} {spec!r}"
    interface, sep, channel = str(spec).partition(":")
    interface = interface.strip()
    if not sep or not interface or not channel:
        found = "no ':'" if not sep else ("no interface" if not interface else "no channel")
        raise BusError(f"{source}: expected {SPEC_FORM}, found {found}")
    check_interface(interface, source)
    return BusAddress(interface, channel, source)


def resolve_bus(spec: str | None = None, *, interface: str | None = None,
                channel: object = None, what: str = "--bus") -> BusAddress:
    """Say which bus to open: the spec, else the given parts completed by python-can's own
    configuration (``can.util.load_config``: ``~/.canrc``, ``CAN_INTERFACE``, ``CAN_CHANNEL``).

    Raises
    ------
    BusError
        Malformed spec, unknown interface, both forms given, or nothing names an interface.
    """
    if spec is not None:
        if interface is not None or channel is not None:
            raise BusError(f"{what} {spec!r}: give either {what} or --interface/--channel, "
                           f"not both")
        return parse_bus(spec, what)
    given = {k: v for k, v in (("interface", interface), ("channel", channel)) if v is not None}
    source = (" ".join(f"--{k} {v!r}" for k, v in given.items()) or "python-can configuration")
    if interface is not None:
        check_interface(interface, source)
    try:
        config = dict(can.util.load_config(config=given))
    except can.CanInterfaceNotImplementedError as exc:
        if _no_interface(exc):
            raise BusError(
                f"no bus given: pass {what} {SPEC_FORM}, or name one in python-can's "
                f"configuration (CAN_INTERFACE and CAN_CHANNEL, or ~/.canrc)"
            ) from None
        raise BusError(f"{source}: cannot open: {exc} (known: "
                       f"{', '.join(known_interfaces())})") from None
    except Exception as exc:  # a malformed ~/.canrc and the like
        raise BusError(f"{source}: cannot read python-can's configuration: {exc}") from exc
    found_interface = config.pop("interface")
    found_channel = config.pop("channel", None)
    if not given:
        source = f"python-can configuration ({found_interface}:{found_channel})"
    return BusAddress(found_interface, found_channel, source, tuple(sorted(config.items())))


def _no_interface(exc: Exception) -> bool:
    # python-can says 'Unknown interface type "None"' when no source named an interface
    return '"None"' in str(exc)


def open_bus(address: BusAddress, **kwargs: object) -> can.BusABC:
    """Open the bus at ``address`` with further python-can arguments.

    Raises
    ------
    BusError
        One line naming the spec: the interface failed to load or the channel cannot be opened.
    """
    options = {**dict(address.options), **kwargs}
    try:
        return can.Bus(interface=address.interface, channel=address.channel, **options)
    except Exception as exc:  # python-can raises many kinds here (ImportError, OSError, ...)
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusError(f"{address.source}: cannot open interface {address.interface!r} "
                       f"channel {address.channel!r}: {detail}") from exc

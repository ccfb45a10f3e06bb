"""The Dask cluster address of a run: parsed and the scheduler reached before any stage runs.

A run given ``dask_address`` fans its FMU sweeps out to a standing Dask scheduler. The address is
checked at the start of the run, so a typo or a scheduler that is down costs a second, not the five
stages before the first sweep:

* :func:`parse_dask_address`: ``tcp://host:port`` (or ``tls://``); anything else is a
  :class:`DaskAddressError` naming the value and the expected form;
* :func:`check_dask_scheduler`: the parsed address, a TCP connection within ``timeout_s``, then a Dask
  client handshake (so another service on that port is refused too); failure is a
  :class:`DaskSchedulerUnreachable` naming the address, the time waited and the cause.
"""

from __future__ import annotations

import socket
import threading
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from carparam.errors import CarparamError

__all__ = [
    "DEFAULTS",
    "DaskAddress",
    "DaskAddressError",
    "DaskSchedulerUnreachable",
    "parse_dask_address",
    "check_dask_scheduler",
]

#: cluster check settings (one place)
DEFAULTS: dict[str, Any] = {
    "schemes": ("tcp", "tls"),
    "timeout_s": 5.0,  # TCP connect and Dask handshake, each [s]
}


class DaskAddressError(CarparamError, ValueError):
    """The Dask scheduler address is malformed."""


class DaskSchedulerUnreachable(CarparamError, ConnectionError):
    """No Dask scheduler answers at a well-formed address."""


@dataclass(frozen=True)
class DaskAddress:
    """A parsed scheduler address."""

    scheme: str  #: ``tcp`` or ``tls``
    host: str  #: host name or IP address
    port: int  #: TCP port

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}://{host}:{self.port}"


def parse_dask_address(address: str) -> DaskAddress:
    """Parse ``tcp://host:port`` (or ``tls://host:port``).

    Raises
    ------
    DaskAddressError
        Not a string, another scheme, no host, no port or a port outside 1..65535.
    """
    expected = "expected tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)"
    if not isinstance(address, str) or not address.strip():
        raise DaskAddressError(f"dask_address = {address!r} is empty; {expected}")
    text = address.strip()
    if "://" not in text:
        raise DaskAddressError(f"dask_address = {address!r} has no scheme; {expected}")
    parts = urlsplit(text)
    if parts.scheme not in DEFAULTS["schemes"]:
        raise DaskAddressError(
            f"dask_address = {address!r}: scheme {parts.scheme!r} is not one of "
            f"{', '.join(DEFAULTS['schemes'])}; {expected}"
        )
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise DaskAddressError(f"dask_address = {address!r} has a path or query; {expected}")
    try:
        port = parts.port
    except ValueError:
        raise DaskAddressError(f"dask_address = {address!r}: port is not a number in 1..65535; {expected}") from None
    if not parts.hostname:
        raise DaskAddressError(f"dask_address = {address!r} has no host; {expected}")
    if port is None or not 1 <= port <= 65535:
        raise DaskAddressError(f"dask_address = {address!r} has no port; {expected}")
    return DaskAddress(parts.scheme, parts.hostname, port)


def check_dask_scheduler(address: str, *, timeout_s: float = DEFAULTS["timeout_s"]) -> DaskAddress:
    """Parse ``address`` and reach the Dask scheduler there; return the parsed address.

    Parameters
    ----------
    address : str
        ``tcp://host:port``.
    timeout_s : float
        Limit of the TCP connection and of the Dask handshake, each [s].

    Raises
    ------
    DaskAddressError
        Malformed address (see :func:`parse_dask_address`).
    DaskSchedulerUnreachable
        No TCP connection within ``timeout_s`` (refused, unknown host, timeout), or something that
        is not a Dask scheduler answers there.
    """
    parsed = parse_dask_address(address)
    hint = "start the scheduler (dask scheduler --port PORT) or check the host and port"
    try:
        with socket.create_connection((parsed.host, parsed.port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise DaskSchedulerUnreachable(
            f"Dask scheduler at {parsed} not reachable within {timeout_s:g} s ({exc.__class__.__name__}: {exc}); {hint}"
        ) from None
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a dependency
        raise DaskSchedulerUnreachable("dask_address given but the 'distributed' package is not installed") from None
    # the handshake in a daemon thread with a hard deadline: a silent service on the port can keep
    # Client() waiting well past its own timeout
    box: dict = {}

    def connect():
        try:
            box["client"] = Client(str(parsed), timeout=f"{timeout_s}s", set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - reported below with its class name
            box["error"] = exc

    worker = threading.Thread(target=connect, daemon=True, name="carparam-dask-check")
    worker.start()
    worker.join(2.0 * timeout_s + 1.0)
    if "client" not in box:
        why = box["error"].__class__.__name__ if "error" in box else "no answer"
        raise DaskSchedulerUnreachable(
            f"{parsed} accepts connections but no Dask scheduler answered within {timeout_s:g} s ({why}); {hint}"
        )
    box["client"].close()
    return parsed

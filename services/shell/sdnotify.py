"""The systemd notify protocol (sd_notify(3)), for units of Type=notify with WatchdogSec:
READY=1 once the service is up, WATCHDOG=1 from its main loop, STOPPING=1 on the way out.
A datagram to the socket systemd names in $NOTIFY_SOCKET; nothing at all without it."""

from __future__ import annotations

import os
import socket


class Notifier:
    def __init__(self, environ=os.environ):
        addr = environ.get("NOTIFY_SOCKET", "")
        if addr.startswith("@"):  # an abstract socket
            addr = "\0" + addr[1:]
        self._addr = addr or None
        self._sock = None
        if self._addr:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        usec = environ.get("WATCHDOG_USEC", "")
        pid = environ.get("WATCHDOG_PID", "")
        # systemd asks for a ping at least every WATCHDOG_USEC; ping at half that
        self.watchdog_period_s = int(usec) / 2e6 if usec.isdigit() and (not pid or pid == str(os.getpid())) else None

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, state: str) -> None:
        if self._sock is None:
            return
        try:
            self._sock.sendto(state.encode(), self._addr)
        except OSError:
            pass  # systemd gone (shutdown): nothing to tell

    def ready(self, status: str = "") -> None:
        self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> None:
        self.notify("WATCHDOG=1")

    def stopping(self) -> None:
        self.notify("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

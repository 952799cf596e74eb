"""The plant's end of a serial simulator link (a board's HIL port, or a pty for tests)."""

from __future__ import annotations

import os
import select


class SerialPort:
    """The plant's end of a serial plant link: a device, or a pseudo-terminal it creates.

    ``device``: an existing serial device opened with pyserial (one end of a
    ``socat`` pair, a USB adapter wired to a board's HIL port). ``pty_link``:
    the plant creates a pty pair itself, keeps the master (and the slave
    open, so reads block instead of failing while no autopilot is attached),
    sets the line raw and links ``pty_link`` to the slave device, as udev's
    ``/dev/serial/by-id`` names do; the autopilot opens ``pty_link``.
    :meth:`unplug` closes the plant's side (and removes the link, as a USB
    unplug removes the device), :meth:`replug` makes a new one at the same
    path. The baud rate is the device's (a pty ignores it).
    """

    def __init__(self, device: str | None = None, baud: int = 921600, pty_link: str | None = None) -> None:
        if (device is None) == (pty_link is None):
            raise ValueError("give a serial device or a pty link path, not both")
        self.device, self.baud, self.pty_link = device, int(baud), pty_link
        self._fd = -1
        self._slave = -1
        self._ser = None
        self.plugged = False

    def describe(self) -> str:
        return f"pty {self.pty_link}" if self.pty_link else f"serial:{self.device}:{self.baud}"

    def open(self) -> None:
        if self.pty_link:
            import tty

            master, slave = os.openpty()
            tty.setraw(slave)  # binary frames: no echo, no CR/LF translation
            tmp = f"{self.pty_link}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.pty_link)
            self._fd, self._slave = master, slave
        else:
            import serial

            try:
                self._ser = serial.Serial(self.device, self.baud, timeout=0, write_timeout=0)
            except serial.SerialException as exc:
                raise OSError(f"cannot open {self.describe()}: {exc}") from None
            self._fd = self._ser.fileno()
        self.plugged = True

    def fileno(self) -> int:
        return self._fd

    def readable(self, timeout_s: float) -> bool:
        r, _, _ = select.select([self._fd], [], [], timeout_s)
        return bool(r)

    def recv(self, n: int) -> bytes:
        try:
            return os.read(self._fd, n)
        except BlockingIOError:
            return b""
        except OSError:  # EIO: nobody on the other side of a device (not of our own pty)
            return b""

    def sendall(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self._fd, view):]
            except BlockingIOError:
                select.select([], [self._fd], [], 0.1)
            except OSError:
                return  # nobody listening: the frame is re-sent when the autopilot speaks

    def unplug(self) -> None:
        if self.pty_link and os.path.lexists(self.pty_link):
            os.unlink(self.pty_link)
        self.close()

    def replug(self) -> None:
        self.open()

    def close(self) -> None:
        if self._ser is not None:
            self._ser.close()
            self._ser = None
        else:
            for fd in (self._fd, self._slave):
                if fd >= 0:
                    os.close(fd)
        self._fd = self._slave = -1
        self.plugged = False

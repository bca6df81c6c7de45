"""The official Dynamixel SDK and its serial port, as the backend and ``gaitdeck calibrate`` use them.

Timing: the SDK's reply timeout is 2 x its 16 ms USB latency timer + 2 ms = 34 ms for every
missing reply. ``reply_timeout_ms`` overrides it (through a PortHandler subclass); by default it
is computed the SDK's way from the adapter's real latency timer when sysfs has it (FTDI
adapters: set it to 1 ms), else the SDK's 34 ms.
"""

from __future__ import annotations

import os
import select
import time

from .base import BackendError

__all__ = ["link_errors", "load_sdk", "port_class", "usb_latency_timer_ms"]

_SDK = None
_PORT_CLASS = None


def load_sdk():
    """The official SDK, imported on first use."""
    global _SDK
    if _SDK is None:
        try:
            import dynamixel_sdk
        except ImportError as e:  # pragma: no cover - it is a dependency
            raise BackendError("the dynamixel backend needs the official SDK: pip install dynamixel-sdk") from e
        _SDK = dynamixel_sdk
    return _SDK


def link_errors() -> tuple[type[BaseException], ...]:
    """What the SDK's port raises when the device goes away: pyserial's SerialException (an
    OSError) on read / write, termios.error from clearPort's tcflush on a closed pty."""
    errors: tuple[type[BaseException], ...] = (OSError,)
    try:
        import termios
        errors += (termios.error,)
    except ImportError:  # pragma: no cover - not on Linux
        pass
    return errors


def port_class():
    """``dynamixel_sdk.PortHandler`` with a configurable reply timeout (the SDK fixes 34 ms),
    a race-free timeout and a wait that sleeps in the kernel instead of spinning.

    The SDK's receive loop reads the port, then asks ``isPacketTimeout``: a thread descheduled
    between the two (CPU load, the GIL) wakes past the deadline with the reply waiting unread
    and reports COMM_RX_TIMEOUT. Here the timeout holds only when a read that started after the
    deadline found nothing. The SDK also polls the port without sleeping: on a pty that spin
    takes the CPU the emulated servos need to answer, so ``readPort`` waits in ``select`` for
    the first byte (at most until the deadline). ``getCurrentTime`` is monotonic (the SDK's
    wall clock jumps with NTP).
    """
    global _PORT_CLASS
    if _PORT_CLASS is None:
        sdk = load_sdk()

        class _Port(sdk.PortHandler):
            reply_timeout_ms = 34.0
            _read_at_ms = 0.0  # when the last readPort looked at the port [ms, getCurrentTime]

            def getCurrentTime(self):  # noqa: N802 - the SDK's name
                return time.monotonic() * 1e3

            def setPacketTimeout(self, packet_length):  # noqa: N802
                self.packet_start_time = self.getCurrentTime()
                self.packet_timeout = self.tx_time_per_byte * packet_length + self.reply_timeout_ms

            def readPort(self, length):  # noqa: N802
                if not self.ser.in_waiting:
                    left_ms = self.packet_start_time + self.packet_timeout - self.getCurrentTime()
                    if left_ms > 0:
                        select.select([self.ser.fileno()], [], [], left_ms / 1e3)
                self._read_at_ms = self.getCurrentTime()
                return self.ser.read(length)

            def isPacketTimeout(self):  # noqa: N802
                if self._read_at_ms - self.packet_start_time > self.packet_timeout:
                    self.packet_timeout = 0
                    return True
                return False

        _PORT_CLASS = _Port
    return _PORT_CLASS


def usb_latency_timer_ms(device: str) -> float | None:
    """The FTDI latency timer of a USB serial adapter [ms], from sysfs; None if not found."""
    name = os.path.basename(os.path.realpath(device))
    try:
        with open(f"/sys/bus/usb-serial/devices/{name}/latency_timer") as f:
            return float(f.read().strip())
    except (OSError, ValueError):
        return None

"""An emulated Dynamixel servo chain on a pseudo-terminal, for the unmodified dynamixel-sdk.

:class:`ServoChain` opens a pty pair; the controller side (the SDK's ``PortHandler``, the bridge)
opens the slave path (``/dev/pts/N``) like a USB2Dynamixel, and the emulator answers the
instruction packets it reads from the master side with status packets, as real servos do.

Parts: ``servo`` (one servo: control table, access rules, motion, errors), ``bus`` (instructions
in, timed replies out, injected faults), ``line`` (the pty and its thread), ``chain`` (the
public object and its calls), ``process`` (the emulator in a process of its own, the default),
``config`` and ``errors``; ``python -m gaitdeck.hardware.dynamixel.emulator --help`` serves a
standalone chain.

Not emulated (stored, without effect): 1.0 wheel mode (both angle limits 0: the servo stays),
2.0 operating modes other than position control, Drive Mode (reverse, master/slave dual mode),
Homing Offset, indirect addresses, Bus Watchdog, Profile Acceleration, compliance slope / punch
(the servo tracks its goal exactly at the speed limit).
"""

from .bus import BusEmulator, BusStats, Fault, LoggedPacket
from .chain import ServoChain
from .config import ChainConfig, ServoSpec
from .errors import ChainConfigError, ChainStateError, ServoSimError, UnknownServoError
from .servo import EmulatedServo, ServoState

__all__ = [
    "ServoChain", "ServoSpec", "ChainConfig", "ServoState", "BusStats", "LoggedPacket", "Fault", "BusEmulator",
    "EmulatedServo", "ServoSimError", "UnknownServoError", "ChainStateError", "ChainConfigError",
]

"""The emulated chain: bus and pty line, here or in a process of their own, and the calls that
inspect it, load it and make it misbehave.

Every call (``state``, ``inject``, ``set_loads``, ...) is written once, as a method marked
``@chain_call``: it runs where the bus is. With ``isolation="thread"`` (and inside the emulator
process) that is here; with ``isolation="process"`` the call and its arguments go to the
emulator process, which runs the same method and sends back the result or the error.
"""

from __future__ import annotations

import functools
import math
import numbers
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import fields

from ..models import DynamixelModel, get_model
from ..packets import Protocol
from .bus import BusEmulator, BusStats, Fault, LoggedPacket
from .config import ChainConfig, ServoSpec
from .errors import ChainConfigError, ChainStateError
from .line import LineServer
from .process import EmulatorProcess
from .servo import ServoState

__all__ = ["ServoChain", "ManualClock", "CHAIN_CALLS", "chain_call"]

#: name -> body of every chain call; the emulator process runs a call it is sent from here
CHAIN_CALLS: dict[str, Callable] = {}


def chain_call(body: Callable) -> Callable:
    """Mark a :class:`ServoChain` method as a chain call: it runs where the bus is (see the module)."""
    name = body.__name__
    CHAIN_CALLS[name] = body

    @functools.wraps(body)
    def call(chain: ServoChain, *args, **kwargs):
        if chain._process is not None:
            return chain._process.call(name, _plain(args), _plain(kwargs))
        return body(chain, *args, **kwargs)

    return call


def _plain(value):
    """Numbers as built-in ints and floats, in containers too: a numpy scalar would make the
    emulator process import numpy in the middle of a call."""
    if isinstance(value, (bool, str, bytes)) or value is None:
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, Mapping):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


class ManualClock:
    """Simulated time [s] for chains built with ``manual_clock=True``: moves only when advanced."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt_s: float) -> None:
        if not dt_s >= 0:
            raise ValueError(f"the clock only moves forward: dt_s = {dt_s}")
        self.t += dt_s


class ServoChain:
    """An emulated chain of Dynamixel servos behind a pty; the SDK opens ``device_path``.

    ``servos``: ``{id: model}`` or :class:`ServoSpec` s (or ``(id, model)`` pairs). One protocol per
    chain (inferred from the models). The servos' Baud Rate registers are set to ``baud_rate``
    and Return Delay Time to ``return_delay_us`` (factory: 57600 bit/s and 500 us).

    Use as a context manager, or ``start()`` / ``stop()``. The chain calls work the same in both
    isolation modes; ``manual_clock=True`` freezes the physics until ``advance(dt_s)`` (replies
    are still immediate), for exact motion tests.
    """

    def __init__(self, servos: Mapping[int, str | DynamixelModel] | Iterable[ServoSpec | tuple[int, str]], *,
                 protocol: float | int | None = None, isolation: str = "process", start_timeout_s: float = 20.0,
                 **settings):
        """settings: the :class:`ChainConfig` fields past the servos and the protocol (baud_rate,
        return_delay_us, emulate_wire_time, manual_clock, seed, temperature_c, voltage_v,
        allow_factory_reset, inter_byte_timeout_s), with its defaults."""
        unknown = sorted(set(settings) - {f.name for f in fields(ChainConfig)} - {"servos", "protocol"})
        if unknown:
            raise ChainConfigError(f"{unknown[0]}: not a chain setting (see ChainConfig)")
        specs = self._specs(servos)
        models = {s.id: get_model(s.model) for s in specs}
        protocols = {m.protocol for m in models.values()}
        if len(protocols) != 1:
            raise ChainConfigError(f"one protocol per chain; these models mix {sorted(p.value for p in protocols)}")
        chain_protocol = protocols.pop()
        if protocol is not None and Protocol.of(protocol) is not chain_protocol:
            raise ChainConfigError(f"protocol {protocol} asked, but the models speak {chain_protocol.value}.0")
        config = ChainConfig(servos=tuple(ServoSpec(s.id, get_model(s.model).name, s.position_ticks) for s in specs),
                             protocol=int(chain_protocol), **settings)
        for dxl_id, m in models.items():
            top = 253 if chain_protocol is Protocol.V1 else 252
            if not 0 <= dxl_id <= top:
                raise ChainConfigError(f"servo ID {dxl_id} out of range 0..{top} for protocol {chain_protocol.value}.0")
            try:
                m.baud_register_for(config.baud_rate)
            except ValueError as e:
                raise ChainConfigError(str(e)) from e
        if not 0 <= config.return_delay_us <= 508:
            raise ChainConfigError(f"return_delay_us must be 0..508 (register 0..254 x 2 us), not "
                                   f"{config.return_delay_us}")
        if isolation not in ("process", "thread"):
            raise ChainConfigError(f"isolation must be 'process' or 'thread', not {isolation!r}")
        self._setup(config, isolation, start_timeout_s)

    @classmethod
    def from_config(cls, config: ChainConfig, isolation: str = "thread") -> ServoChain:
        """A chain of a checked config (the emulator process builds its own from the one it is sent)."""
        chain = cls.__new__(cls)
        chain._setup(config, isolation, 20.0)
        return chain

    def _setup(self, config: ChainConfig, isolation: str, start_timeout_s: float) -> None:
        self.config = config
        self.isolation = isolation
        self.start_timeout_s = start_timeout_s
        self._process: EmulatorProcess | None = None  # isolation="process", started
        self._bus: BusEmulator | None = None  # isolation="thread", started
        self._line: LineServer | None = None
        self._clock: Callable[[], float] | ManualClock = time.monotonic

    @staticmethod
    def _specs(servos) -> list[ServoSpec]:
        if isinstance(servos, Mapping):
            items = [ServoSpec(int(i), m.name if isinstance(m, DynamixelModel) else str(m)) for i, m in servos.items()]
        else:
            items = []
            for s in servos:
                if isinstance(s, ServoSpec):
                    items.append(s)
                else:
                    dxl_id, m = s
                    items.append(ServoSpec(int(dxl_id), m.name if isinstance(m, DynamixelModel) else str(m)))
        if not items:
            raise ChainConfigError("a chain needs at least one servo")
        ids = [s.id for s in items]
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        if dupes:
            raise ChainConfigError(f"duplicate servo IDs {dupes}")
        return items

    # -- lifecycle -----------------------------------------------------------------------------

    @property
    def protocol(self) -> Protocol:
        return Protocol.of(self.config.protocol)

    @property
    def baud_rate(self) -> int:
        return self.config.baud_rate

    @property
    def running(self) -> bool:
        return self._process is not None or self._line is not None

    @property
    def device_path(self) -> str:
        """The pty slave (``/dev/pts/N``) to give to ``dynamixel_sdk.PortHandler``."""
        if self._process is not None:
            return self._process.device_path
        if self._line is not None:
            return self._line.path
        raise ChainStateError("the chain is not started: call start() or use it as a context manager")

    @property
    def pid(self) -> int | None:
        """The emulator process's ID; None while it runs in this process (or is not started)."""
        return self._process.pid if self._process is not None else None

    @property
    def scheduling(self) -> str:
        """How the emulator is scheduled: ``'SCHED_FIFO 60'`` in its own process where the OS
        allows it, else ``'normal (...)'`` with the reason."""
        if self._process is not None:
            return self._process.scheduling
        self._bus_here()
        return "normal (in the caller's process)"

    def start(self) -> ServoChain:
        if self.running:
            return self
        if self.isolation == "process":
            self._process = EmulatorProcess(self.config, self.start_timeout_s)
            return self
        self._clock = ManualClock() if self.config.manual_clock else time.monotonic
        bus = BusEmulator(self.config, self._clock)
        line = LineServer(bus)
        line.start()
        self._bus, self._line = bus, line
        return self

    def stop(self) -> None:
        if self._line is not None:
            self._line.stop()
        self._bus = self._line = None
        if self._process is not None:
            self._process.stop()
            self._process = None

    def __enter__(self) -> ServoChain:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __del__(self):
        try:
            self.stop()
        except Exception:
            pass

    def _bus_here(self) -> BusEmulator:
        """The bus of a chain running in this process; the reason it cannot be used otherwise."""
        if self._bus is None:
            raise ChainStateError("the chain is not started: call start() or use it as a context manager")
        if self._line.error is not None:
            raise ChainStateError(f"the emulator's server thread stopped: {self._line.error!r}")
        return self._bus

    # -- inspection ----------------------------------------------------------------------------

    @chain_call
    def sync(self, timeout_s: float = 2.0) -> None:
        """Wait until the emulator has processed every byte already written to the port.

        Broadcast instructions (SYNC_WRITE, ACTION...) get no reply, so without this an
        inspection call could overtake them.
        """
        self._bus_here()
        if not self._line.drain(timeout_s):
            raise ChainStateError(f"the emulator did not catch up with the line within {timeout_s} s")

    @property
    @chain_call
    def ids(self) -> list[int]:
        """Current IDs (a WRITE to ID changes them)."""
        bus = self._bus_here()
        with bus.lock:
            return [s.id for s in bus.servos]

    @chain_call
    def state(self, dxl_id: int) -> ServoState:
        bus = self._bus_here()
        with bus.lock:
            return bus.servo(dxl_id).snapshot(self._clock())

    @chain_call
    def states(self) -> dict[int, ServoState]:
        bus = self._bus_here()
        with bus.lock:
            now = self._clock()
            return {s.id: s.snapshot(now) for s in bus.servos}

    @chain_call
    def read_register(self, dxl_id: int, name: str) -> int:
        """A control-table item by name or role (``'goal_position'``, ``'speed_limit'``), raw."""
        bus = self._bus_here()
        with bus.lock:
            s = bus.servo(dxl_id)
            now = self._clock()
            s.update(now)
            s._refresh(now)
            return s.get(name)

    @chain_call
    def write_register(self, dxl_id: int, name: str, value: int) -> None:
        """Set an item directly, bypassing the access rules (test setup, e.g. a Lock or a Shutdown value)."""
        self._change(dxl_id, lambda s: s.put(name, value))

    @chain_call
    def stats(self) -> BusStats:
        bus = self._bus_here()
        with bus.lock:
            return bus.stats()

    @chain_call
    def packet_log(self, last: int | None = None) -> list[LoggedPacket]:
        bus = self._bus_here()
        with bus.lock:
            log = list(bus.log)
        return log[-last:] if last else log

    @chain_call
    def reset(self) -> None:
        """Power-cycle all servos to the chain's start state; clear faults, loads, stats, log."""
        bus = self._bus_here()
        with bus.lock:
            bus.reset()

    # -- physics hooks -------------------------------------------------------------------------

    def _change(self, dxl_id: int | None, change: Callable) -> None:
        """Apply ``change`` to one servo (all: None) at the clock's time, motion brought up to it first."""
        bus = self._bus_here()
        with bus.lock:
            now = self._clock()
            for s in bus.servos if dxl_id is None else [bus.servo(dxl_id)]:
                s.update(now)
                change(s)
                s.update(now)

    @chain_call
    def set_load(self, dxl_id: int, torque_nm: float) -> None:
        """Torque the servo must give [N m], + counter-clockwise (toward increasing ticks)."""
        self.set_loads({dxl_id: torque_nm})

    @chain_call
    def set_loads(self, torques_nm: Mapping[int, float]) -> None:
        """Several loads in one call (one round trip to the emulator process)."""
        bus = self._bus_here()
        with bus.lock:
            for dxl_id, tau in torques_nm.items():
                if not math.isfinite(tau):
                    raise ValueError(f"load torque of servo {dxl_id} must be finite, not {tau}")
                self._change(dxl_id, lambda s, tau=float(tau): setattr(s, "load_nm", tau))

    @chain_call
    def set_temperature(self, dxl_id: int, temperature_c: float) -> None:
        self._change(dxl_id, lambda s: setattr(s, "temperature_c", float(temperature_c)))

    @chain_call
    def set_voltage(self, voltage_v: float, dxl_id: int | None = None) -> None:
        """Supply voltage [V] of one servo or of all; speed and stall torque scale with it."""
        self._change(dxl_id, lambda s: setattr(s, "voltage_v", float(voltage_v)))

    @chain_call
    def set_present_position(self, dxl_id: int, ticks: float) -> None:
        """Move the horn from outside (by hand, or the physics with torque off)."""
        self._change(dxl_id, lambda s: setattr(s, "pos", float(ticks)))

    @chain_call
    def advance(self, dt_s: float) -> None:
        """Move the manual clock forward [s] (chains built with ``manual_clock=True``)."""
        bus = self._bus_here()
        if not isinstance(self._clock, ManualClock):
            raise ChainStateError("advance() needs a chain built with manual_clock=True")
        with bus.lock:
            self._clock.advance(float(dt_s))

    # -- faults --------------------------------------------------------------------------------

    @chain_call
    def inject(self, dxl_id: int, fault: Fault | str, *, count: int | None = None, probability: float = 1.0,
               delay_s: float = 0.1, error_bits: int = 0, noise: bytes = b"\x00\x55\xaa\xff\x13") -> None:
        """Make a servo misbehave on the bus.

        ``count``: how many replies (for DISAPPEAR: instructions) it affects; None until
        ``clear_faults``. ``probability``: chance per reply (the chain's ``seed`` makes it
        repeatable). ``delay_s`` for LATE_REPLY (the SDK gives up after about 34 ms at 1 Mbps),
        ``error_bits`` for ERROR_BIT (1.0: :class:`P1ErrorBit`; 2.0: the whole error byte, e.g.
        ``P2_ALERT``), ``noise`` for NOISE.
        """
        bus = self._bus_here()
        with bus.lock:
            bus.inject(dxl_id, fault, count=count, probability=probability, delay_s=delay_s,
                       error_bits=error_bits, noise=noise)

    @chain_call
    def clear_faults(self, dxl_id: int | None = None) -> None:
        bus = self._bus_here()
        with bus.lock:
            bus.clear_faults(dxl_id)

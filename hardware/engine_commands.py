"""The engine's commands: typed values queued from any thread and taken at the start of the
next tick, and the ticket that lets a sender cancel one the engine has not taken yet.

A command with a ``reply`` is answered from the engine thread with what the engine did
(``reply(done, reasons, detail)``). One queued with a :class:`Ticket` is carried out only if
the engine takes the ticket before its sender cancels it: never both.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Union

from .staged_set import StagedSet

#: ``reply(done, reasons, detail)``, called from the engine thread
Reply = Callable[[bool, list[str], str], None]


class Ticket:
    """A submitted command's claim: taken by the engine or cancelled by its sender, whichever
    comes first (under a lock, so a command answered "not taken" is never carried out)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.state = "pending"

    def _settle(self, to: str) -> bool:
        with self._lock:
            if self.state == "pending":
                self.state = to
            return self.state == to

    def take(self) -> bool:
        return self._settle("taken")

    def cancel(self) -> bool:
        return self._settle("cancelled")


@dataclass(frozen=True)
class Start:
    """Walk the staged set (or the last one walked) from the stand pose."""

    reply: Reply | None = None


@dataclass(frozen=True)
class Stop:
    """Finish the cycle under way, then stand down."""

    reply: Reply | None = None


@dataclass(frozen=True)
class Estop:
    """Goals to the stand pose at the servos' speed limit, held until reset."""


@dataclass(frozen=True)
class Reset:
    """From estop, fault or fallen back to standing."""

    reply: Reply | None = None


@dataclass(frozen=True)
class Stage:
    """Stage ``staged`` for the next cycle boundary (or the next start)."""

    staged: StagedSet
    reply: Reply | None = None


@dataclass(frozen=True)
class Disturb:
    """Push the simulated robot's torso by ``impulse_n_s`` (3,) [N s]."""

    impulse_n_s: Any


Command = Union[Start, Stop, Estop, Reset, Stage, Disturb]

#: the commands by the name they have on the wire (the bridge's message types, the engine
#: process' pipe)
BY_KIND: dict[str, type] = {"start": Start, "stop": Stop, "estop": Estop, "reset": Reset, "stage": Stage,
                            "disturb": Disturb}


def command_of(kind: str, **args) -> Command:
    """The command named ``kind`` with its fields."""
    try:
        cls = BY_KIND[kind]
    except KeyError:
        raise ValueError(f"unknown engine command {kind!r}; known: {', '.join(BY_KIND)}") from None
    return cls(**args)


class CommandQueue:
    """Commands from any thread, taken by the engine thread in the order they came."""

    def __init__(self):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()

    def put(self, command: Command, ticket: Ticket | None = None) -> None:
        self._queue.put((command, ticket))

    def take(self) -> Iterator[Command]:
        """The commands queued so far whose ticket (if any) the engine could take: the others'
        senders gave up waiting and answered them as not carried out."""
        while True:
            try:
                command, ticket = self._queue.get_nowait()
            except queue.Empty:
                return
            if ticket is None or ticket.take():
                yield command


__all__ = ["Reply", "Ticket", "Start", "Stop", "Estop", "Reset", "Stage", "Disturb", "Command", "BY_KIND",
           "command_of", "CommandQueue"]

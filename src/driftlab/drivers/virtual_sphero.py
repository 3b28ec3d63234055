"""The virtual Sphero: emulated Sphero Minis, SPRK+ and Sphero 2.0 that spherov2's own client code drives.

A :class:`VirtualSpheroFleet` holds N :class:`VirtualSphero` toys whose motion is one shared
:class:`~driftlab.robot.model.SpheroModel` (toy ``i`` is robot ``i``).  The model is advanced
either explicitly (:meth:`VirtualSpheroFleet.step`, deterministic, for tests) or in real time
by a background clock (:meth:`VirtualSpheroFleet.start_clock`).  The toys are reached

- in-process, through :attr:`VirtualSpheroFleet.adapter`: a class with spherov2's adapter
  interface (``scan_toys``, ``scan_toy``, ``__init__(address)``, ``set_callback``, ``write``,
  ``close``, the interface of ``spherov2.adapter.bleak_adapter.BleakAdapter``), to pass as
  ``adapter=`` to ``spherov2.scanner.find_toy`` or to a toy class;
- from another process, through :class:`~driftlab.drivers.tcp_relay.TcpRelayServer`, the
  server side of spherov2's TCP adapter protocol.

What a toy emulates.  The advertised name picks the toy and its protocol (:data:`NAME_PREFIXES`):
``SM-…`` a Sphero Mini (API v2, below); ``SK-…`` a SPRK+ and ``Sphero-…`` a Sphero 2.0 / SPRK,
both speaking the Sphero API v1 of the thesis's robots (:mod:`driftlab.drivers.packet_v1`, the
command set of :mod:`driftlab.drivers.virtual_commands_v1`) over the GATT characteristics of
spherov2's ``Sphero`` class: commands written to :data:`V1_COMMAND_CHARACTERISTIC`, responses and
asynchronous messages notified from :data:`V1_RESPONSE_CHARACTERISTIC`, the anti-DoS, TX-power
and wake characteristics recorded (a write to the wake one wakes the toy).  spherov2's scanner
makes an ``SK-`` toy a ``spherov2.toy.sprk2.Sprk2``; a ``Sphero-`` name matches more than one of
its classes, so a client names the class: ``find_toy(..., toy_types=[Sphero])``.

The motion timeout (both protocols): a toy whose timeout is armed stops by itself (as
:meth:`~driftlab.robot.model.SpheroModel.stop`) once it has been moving for the timeout without
a new motion command — the firmware's guard against a client that died.  v1: armed by bit 4
(``ENABLE_MOTION_TIMEOUT``) of the permanent option flags, ``set_motion_timeout`` (02h 34h)
sets it (2000 ms at wake-up); v2: ``set_custom_control_system_timeout`` (16h 22h) arms it (a
real Mini's default is its firmware's; the emulated one has none until set).  Every roll or
drive command with a speed restarts it; the toy's stops are recorded in
:attr:`VirtualSphero.self_stops`.  The fleet applies it at the exact model time it expires.

The Mini.  It is a **Sphero Mini** (names ``SM-…``, so spherov2's scanner makes it a
``spherov2.toy.mini.Mini``; the Mini speaks the v2 protocol without target ids and has the main
RGB LED and the back "aiming" LED of the thesis's Sphero 2.0).  Over GATT it offers the v2 API
characteristic :data:`API_CHARACTERISTIC` (commands written, responses notified in 20-byte
chunks, the BLE payload at the default MTU) and the anti-DoS characteristic
:data:`ANTI_DOS_CHARACTERISTIC` (the Mini's handshake string is recorded).  Packets are decoded
with :mod:`driftlab.drivers.packet` (a malformed packet is dropped and recorded in
:attr:`VirtualSphero.rejected`, as a toy cannot answer what it cannot parse).  Each command
is recorded on receipt (:meth:`VirtualSphero.received`), then, after the optional per-command
delay or hold (link-latency emulation), executed and answered with a response echoing DID, CID
and SEQ, when the FLAGS ask for one.  The command set — each command's DATA parser and effect —
is the table of :mod:`driftlab.drivers.virtual_commands`.  Commands executed:

- drive (DID 0x16): ``drive_with_heading`` (speed 0–255, heading 0–359, flags; the reverse flag
  rolls toward heading + 180°), ``reset_yaw`` (the current heading becomes RCS 0);
- IO (0x1A): ``set_all_leds_with_16_bit_mask`` on the Mini's seven LEDs (aiming = back LED,
  body RGB = main LED, user body RGB);
- power (0x13): ``wake``, ``sleep`` and ``enter_deep_sleep`` (both stop the motors), battery
  voltage, state, percentage and voltage state from the model's charge, and the
  battery-state-changed notification (DID 0x13, CID 0x06, SEQ 0xFF, as spherov2 listens for it)
  when enabled;
- API and shell (0x10): ``ping`` (echoes its data), ``get_api_protocol_version``; connection
  (0x19): ``get_bluetooth_name``.

Acknowledged without effect (spherov2's ``SpheroEduAPI`` sends them on start): sensor
streaming masks, collision detection, gyro-max notifications, locator flags and reset,
stabilization, the idle LED animation.  Answered ``NOT_YET_IMPLEMENTED``: raw motors.  Unknown
commands get ``BAD_DEVICE_ID`` / ``BAD_COMMAND_ID``; bad lengths ``BAD_DATA_LENGTH``; a heading
above 359 ``BAD_PARAMETER_VALUE``.

What it does not emulate: sensor streaming data (no locator, IMU or velocity notifications),
collisions, the inactivity sleep timeout, a real Mini's speed (the motion is the thesis's
Sphero 2.0 speed law of :mod:`driftlab.robot.model`), stabilization off, firmware updates.
The radio is emulated only as far as tests need it: :attr:`VirtualSphero.response_delay_s`,
:meth:`VirtualSphero.hold` / :meth:`VirtualSphero.release` (a stalled link),
:meth:`VirtualSphero.drop_link` and :attr:`VirtualSphero.in_range`.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np

from driftlab.drivers import packet_v1
from driftlab.drivers.packet import Deframer, ErrorCode, Flags, Packet, PacketError, decode, encode
from driftlab.drivers.virtual_commands import COMMANDS, MINI_LEDS, Command, parse_command
from driftlab.drivers.virtual_commands_v1 import DEFAULT_MOTION_TIMEOUT_MS, ENABLE_MOTION_TIMEOUT, parse_command_v1
from driftlab.errors import DriftlabError
from driftlab.robot.model import SpheroModel
from driftlab.validate import check_number

log = logging.getLogger(__name__)

#: A toy's default time from receiving a command to answering it, s: Bluetooth LE's shortest
#: connection interval (7.5 ms; a real Sphero answers 60–120 ms later).  Not 0: spherov2's
#: ``Toy._execute`` queues a packet for its writer thread before ``_wait_packet`` registers the
#: future its answer resolves, and drops an answer nobody waits for — an emulator that answers at
#: once can beat the waiter when the calling thread is descheduled right there, and the caller
#: then waits out spherov2's 10 s (it happened once in CI, on two cores shared with other jobs).
RESPONSE_DELAY_S = 0.0075

#: The v2 API characteristic: commands are written to it and responses notified from it.
API_CHARACTERISTIC = "00010002-574f-4f20-5370-6865726f2121"
#: The anti-DoS characteristic a Mini's client writes its handshake string to.
ANTI_DOS_CHARACTERISTIC = "00020005-574f-4f20-5370-6865726f2121"
#: Payload of one BLE notification at the default ATT MTU of 23 bytes.
NOTIFY_CHUNK_BYTES = 20
#: The sequence number of packets the toy sends on its own (notifications).
NOTIFICATION_SEQ = 0xFF
#: Name prefix of a Sphero Mini's advertisement (spherov2 picks the toy class by it).
NAME_PREFIX = "SM-"
#: The advertised name's prefix → the API version the toy speaks: a Mini (v2), a SPRK+ or a
#: Sphero 2.0 / SPRK (v1).
NAME_PREFIXES = {"SM-": 2, "SK-": 1, "Sphero-": 1}
#: spherov2's ``Sphero`` class (API v1): commands are written here ...
V1_COMMAND_CHARACTERISTIC = "22bb746f-2ba1-7554-2d6f-726568705327"
#: ... and responses and asynchronous messages notified from here.
V1_RESPONSE_CHARACTERISTIC = "22bb746f-2ba6-7554-2d6f-726568705327"
#: The v1 toy's anti-DoS, TX-power and wake characteristics (written by the client at connect).
V1_ANTI_DOS_CHARACTERISTIC = "22bb746f-2bbd-7554-2d6f-726568705327"
V1_TX_POWER_CHARACTERISTIC = "22bb746f-2bb2-7554-2d6f-726568705327"
V1_WAKE_CHARACTERISTIC = "22bb746f-2bbf-7554-2d6f-726568705327"
#: The v1 asynchronous message of a battery state change (data: spherov2's PowerStates).
V1_ASYNC_BATTERY = 0x01


def api_version(name: str) -> int:
    """The API version (1 or 2) of a virtual toy advertised as ``name``; DriftlabError for a name
    no emulated toy has."""
    for prefix, version in NAME_PREFIXES.items():
        if name.startswith(prefix) and len(name) > len(prefix):
            return version
    raise DriftlabError(f"virtual Sphero name {name!r}: expected it to start with one of {', '.join(NAME_PREFIXES)}"
                        " (a Mini, a SPRK+, a Sphero 2.0) and go on")

Callback = Callable[[str, bytearray], None]


class VirtualDevice(NamedTuple):
    """What a scan finds: the advertised name and the address to connect to."""

    name: str
    address: str


@dataclass(frozen=True)
class ReceivedCommand:
    """One command packet as the toy received it (before any emulated delay)."""

    time_s: float  #: simulated time of the fleet's model at receipt
    did: int
    cid: int
    seq: int
    name: str  #: the command's name, "unknown" if the toy has no such command
    args: dict[str, int]  #: the decoded parameters (empty if the packet was refused)
    data: bytes  #: the raw DATA bytes
    error: ErrorCode | packet_v1.ErrorV1  #: the error code the toy answers with (v2 or v1 codes)


@dataclass(frozen=True)
class _Pending:
    """A received command waiting for the toy's firmware thread."""

    packet: Packet | packet_v1.CommandV1
    command: Command | None
    args: dict[str, int]
    error: ErrorCode | packet_v1.ErrorV1


class _ProtocolV2:
    """How a Mini frames, decodes and answers packets (API v2)."""

    version = 2
    command_uuid = notify_uuid = API_CHARACTERISTIC

    @staticmethod
    def deframer() -> Deframer:
        return Deframer()

    @staticmethod
    def decode(frame: bytes) -> tuple[Packet, Command | None, dict[str, int], ErrorCode] | None:
        packet = decode(frame)
        if packet.is_response:
            log.warning("ignored a response packet (DID %d, CID %d)", packet.did, packet.cid)
            return None
        return (packet, *parse_command(packet))

    @staticmethod
    def answer(packet: Packet, error: ErrorCode, data: bytes) -> bytes | None:
        failed = error != ErrorCode.SUCCESS
        if packet.flags & Flags.REQUESTS_RESPONSE or (packet.flags & Flags.REQUESTS_ONLY_ERROR_RESPONSE and failed):
            return encode(packet.response(error, data))
        return None

    @staticmethod
    def battery_notification(state: int) -> bytes:
        return encode(Packet(0, 0x13, 0x06, NOTIFICATION_SEQ, bytes([state])))


class _ProtocolV1:
    """How a Sphero 2.0 / SPRK / SPRK+ frames, decodes and answers packets (API v1)."""

    version = 1
    command_uuid, notify_uuid = V1_COMMAND_CHARACTERISTIC, V1_RESPONSE_CHARACTERISTIC

    @staticmethod
    def deframer() -> packet_v1.DeframerV1:
        return packet_v1.DeframerV1()

    @staticmethod
    def decode(frame: bytes) -> tuple[packet_v1.CommandV1, Command | None, dict[str, int], packet_v1.ErrorV1]:
        command = packet_v1.decode_command(frame)
        return (command, *parse_command_v1(command.did, command.cid, command.data))

    @staticmethod
    def answer(command: packet_v1.CommandV1, error: packet_v1.ErrorV1, data: bytes) -> bytes | None:
        return packet_v1.encode_response(error, command.seq, data) if command.wants_answer else None

    @staticmethod
    def battery_notification(state: int) -> bytes:
        return packet_v1.encode_async(V1_ASYNC_BATTERY, bytes([state - 1]))  # PowerStates = BatteryStates − 1


class _Link:
    """One central's connection to a toy: its callbacks, partial packet and command queue.

    Commands are processed in order on the link's own thread (the toy's "firmware"), so a GATT
    write returns at once, as a BLE write is acknowledged before the toy answers the command.
    :meth:`end` (called by the toy under its lock) stops that thread; queued commands are lost.
    """

    def __init__(self, toy: VirtualSphero, on_drop: Callable[[], None] | None) -> None:
        self.protocol = toy.protocol
        self.deframer = toy.protocol.deframer()
        self.alive = True
        self.on_drop = on_drop
        self._callbacks: list[Callback] = []
        self._send = threading.Lock()  # one packet's chunks are never interleaved with another's
        self._queue: queue.SimpleQueue[_Pending | None] = queue.SimpleQueue()
        threading.Thread(target=toy._process, args=(self,), name=f"{toy.name}-firmware", daemon=True).start()

    def subscribe(self, uuid: str, callback: Callback) -> None:
        if uuid.lower() != self.protocol.notify_uuid:
            raise ValueError(f"characteristic {uuid} does not notify")
        self._callbacks.append(callback)

    def notify(self, wire: bytes) -> None:
        """Send one encoded packet to the central, in 20-byte notifications."""
        uuid = self.protocol.notify_uuid
        with self._send:
            for start in range(0, len(wire), NOTIFY_CHUNK_BYTES):
                for callback in list(self._callbacks):
                    if self.alive:
                        callback(uuid, bytearray(wire[start : start + NOTIFY_CHUNK_BYTES]))

    def submit(self, pending: _Pending) -> None:
        self._queue.put(pending)

    def next(self) -> _Pending | None:
        """The next command to process, or None once the link has ended."""
        pending = self._queue.get()
        return pending if self.alive else None

    def end(self) -> None:
        self.alive = False
        self._queue.put(None)


class VirtualSphero:
    """One emulated Sphero (a Mini, a SPRK+ or a Sphero 2.0, by its name's prefix), robot ``index``
    of its fleet's model (see the module docstring).

    Made by :class:`VirtualSpheroFleet`; tests and logs read its state and records, and steer
    its radio with :attr:`response_delay_s`, :meth:`hold`/:meth:`release`, :meth:`drop_link`
    and :attr:`in_range`.
    """

    def __init__(self, fleet: VirtualSpheroFleet, index: int, name: str, address: str) -> None:
        self.fleet = fleet
        self.index = index
        self.device = VirtualDevice(name, address)
        self.protocol = _ProtocolV1 if api_version(name) == 1 else _ProtocolV2
        #: The motion timeout in ms (v1: the firmware's 2000 ms at wake-up; v2: none until set).
        self.motion_timeout_ms = DEFAULT_MOTION_TIMEOUT_MS if self.protocol.version == 1 else 0
        #: v1 permanent and temporary option flags (bit 4 of ``options`` arms the motion timeout).
        self.options = 0
        self.temporary_options = 0
        #: Model times at which the toy stopped itself (its motion timeout expired), oldest first.
        self.self_stops: list[float] = []
        self._last_motion_s: float | None = None  # model time of the motion command the timeout runs from
        #: Seconds each command takes before it is executed and answered (emulated latency).
        self.response_delay_s = fleet.response_delay_s
        #: False: the toy is not advertised and refuses connections (out of radio range).
        self.in_range = True
        #: How often a central tried to connect (including refused attempts).
        self.connection_attempts = 0
        #: The bytes last written to the anti-DoS characteristic.
        self.anti_dos_written = b""
        self.awake = False
        self.leds = dict.fromkeys(MINI_LEDS, 0)
        #: True once a central enabled the battery-state-changed notification.
        self.battery_notify = False
        self._last_battery_state = self.battery_state()
        self._commands: list[ReceivedCommand] = []
        self._rejected: list[str] = []
        self._link: _Link | None = None
        self._held = False
        self._cond = threading.Condition()

    @property
    def name(self) -> str:
        return self.device.name

    def __repr__(self) -> str:
        return f"VirtualSphero({self.name!r}, index={self.index})"

    # -- state --------------------------------------------------------------------------------

    @property
    def main_led(self) -> tuple[int, int, int]:
        """The body LED colour (spherov2's "main LED"), RGB 0–255."""
        return self.leds["body_red"], self.leds["body_green"], self.leds["body_blue"]

    @property
    def back_led(self) -> int:
        """The back ("aiming") LED brightness, 0–255."""
        return self.leds["aiming"]

    @property
    def position_cm(self) -> np.ndarray:
        """``(2,)`` the toy's position in the arena frame, cm."""
        with self.fleet.lock:
            return self.fleet.model.position_cm[self.index]

    @property
    def rcs_heading_deg(self) -> float:
        """The toy's own (gyro) heading, RCS degrees clockwise, in [0, 360)."""
        with self.fleet.lock:
            return float(self.fleet.model.rcs_heading_deg[self.index])

    @property
    def connected(self) -> bool:
        return self._link is not None

    @property
    def api_version(self) -> int:
        """1 (Sphero 2.0, SPRK, SPRK+) or 2 (Mini)."""
        return self.protocol.version

    @property
    def motion_timeout_s(self) -> float | None:
        """The armed motion timeout in seconds, or None when the toy would roll on forever."""
        armed = self.options & ENABLE_MOTION_TIMEOUT if self.protocol.version == 1 else True
        return self.motion_timeout_ms / 1000 if armed and self.motion_timeout_ms > 0 else None

    def received(self, name: str | None = None) -> list[ReceivedCommand]:
        """The commands received so far (only those called ``name`` if given), oldest first."""
        with self._cond:
            return [c for c in self._commands if name is None or c.name == name]

    @property
    def rejected(self) -> list[str]:
        """Why each malformed packet was dropped, oldest first."""
        with self._cond:
            return list(self._rejected)

    # -- radio --------------------------------------------------------------------------------

    def connect(self, on_drop: Callable[[], None] | None = None) -> _Link:
        """A new link from a central (replacing any older one); ConnectionRefusedError out of range.

        ``on_drop`` is called when the toy drops the link (the TCP relay closes its socket).
        """
        with self._cond:
            self.connection_attempts += 1
            if not self.in_range:
                raise ConnectionRefusedError(f"virtual Sphero {self.name} is out of range")
            old = self._end_link()
            link = self._link = _Link(self, on_drop)
        self._dropped(old)
        log.debug("%s: connected", self.name)
        return link

    def disconnect(self, link: _Link) -> None:
        """The central closed ``link``."""
        with self._cond:
            link.end()
            if self._link is link:
                self._link = None
            self._cond.notify_all()

    def drop_link(self) -> None:
        """Drop the current link as a radio failure would; the central sees it as lost."""
        with self._cond:
            link = self._end_link()
        self._dropped(link)

    def _end_link(self) -> _Link | None:
        """Under the lock: end the current link, wake commands waiting on it, return it."""
        link, self._link = self._link, None
        if link is not None:
            link.end()
            self._cond.notify_all()
        return link

    def _dropped(self, link: _Link | None) -> None:
        if link is not None:
            log.info("%s: link dropped", self.name)
            if link.on_drop is not None:
                link.on_drop()

    def hold(self) -> None:
        """Stall the radio until :meth:`release`: commands (on this link or a new one) are still
        received and recorded, but neither executed nor answered."""
        with self._cond:
            self._held = True

    def release(self) -> None:
        """End a :meth:`hold`: held commands are executed and answered in order."""
        with self._cond:
            self._held = False
            self._cond.notify_all()

    def write(self, link: _Link, uuid: str, data: bytes) -> None:
        """Bytes a central wrote to characteristic ``uuid`` over ``link`` (the GATT write)."""
        if not link.alive:
            raise ConnectionError(f"virtual Sphero {self.name}: the link is lost")
        uuid = uuid.lower()
        if uuid in (ANTI_DOS_CHARACTERISTIC, V1_ANTI_DOS_CHARACTERISTIC):
            self.anti_dos_written = bytes(data)
        elif uuid == self.protocol.command_uuid:
            for frame in link.deframer.feed(data):
                self._receive(link, frame)
        elif self.protocol.version == 1 and uuid == V1_WAKE_CHARACTERISTIC:
            self.awake = True
        elif self.protocol.version == 1 and uuid == V1_TX_POWER_CHARACTERISTIC:
            pass
        else:
            raise ValueError(f"virtual Sphero {self.name} has no writable characteristic {uuid}")

    # -- packets ------------------------------------------------------------------------------

    def _receive(self, link: _Link, frame: bytes) -> None:
        """Decode and record one frame on receipt, and queue it for the firmware thread."""
        try:
            decoded = self.protocol.decode(frame)
        except PacketError as e:
            with self._cond:
                self._rejected.append(str(e))
            log.warning("%s: dropped a malformed packet: %s", self.name, e)
            return
        if decoded is None:  # a response packet, which a toy does not take
            return
        packet, command, args, error = decoded
        name = command.name if command else "unknown"
        log.debug("%s: received %s seq %d %s -> %s", self.name, name, packet.seq, args, error.name)
        with self._cond:
            self._commands.append(
                ReceivedCommand(self.fleet.model.time_s, packet.did, packet.cid, packet.seq, name, args, packet.data,
                                error)
            )
        link.submit(_Pending(packet, command, args, error))

    def _process(self, link: _Link) -> None:
        """The firmware thread of one link: after the emulated latency, execute and answer."""
        while (pending := link.next()) is not None:
            self._wait_for_link(link)
            if not link.alive:
                return
            packet, answer = pending.packet, b""
            if pending.command is not None and pending.error == 0:  # SUCCESS (v2) or OK (v1)
                with self.fleet.lock:
                    answer = pending.command.execute(self, pending.args, packet.data)
            wire = self.protocol.answer(packet, pending.error, answer)
            if wire is not None:
                link.notify(wire)

    def _wait_for_link(self, link: _Link) -> None:
        """The emulated latency: the per-command delay, and any hold (ends early if the link drops)."""
        deadline = time.monotonic() + self.response_delay_s
        with self._cond:
            while link.alive and (self._held or time.monotonic() < deadline):
                self._cond.wait(None if self._held else deadline - time.monotonic())

    def _notify(self, wire: bytes) -> None:
        link = self._link
        if link is not None:
            link.notify(wire)

    # -- what the commands act on (the executors of driftlab.drivers.virtual_commands) ---------

    def robot_mask(self) -> np.ndarray:
        """``(N,)`` True for this toy's robot in the fleet's model (for the model's masked calls)."""
        mask = np.zeros(self.fleet.model.n_robots, dtype=bool)
        mask[self.index] = True
        return mask

    def battery_state(self) -> int:
        """BatteryStates OK (3), LOW (4) or CRITICAL (5) from the model."""
        model = self.fleet.model
        return 3 if model.battery_charged[self.index] else 4 if model.battery_alive[self.index] else 5

    def _check_battery(self) -> None:
        """After a model step: notify a change of battery state if the central asked for it."""
        state = self.battery_state()
        if state != self._last_battery_state:
            self._last_battery_state = state
            if self.battery_notify:
                self._notify(self.protocol.battery_notification(state))

    def moved(self) -> None:
        """A motion command with a speed: the motion timeout runs from now (under the fleet's lock)."""
        self._last_motion_s = self.fleet.model.time_s

    def halted(self) -> None:
        """A stop: no motion timeout runs (under the fleet's lock)."""
        self._last_motion_s = None

    def _timeout_at(self) -> float | None:
        """Model time at which the motion timeout stops the toy, or None (under the fleet's lock)."""
        timeout = self.motion_timeout_s
        if timeout is None or self._last_motion_s is None:
            return None
        return self._last_motion_s + timeout

    def _stop_itself(self) -> None:
        """The motion timeout expired: stop as the firmware does (under the fleet's lock)."""
        self.fleet.model.stop(self.robot_mask())
        self._last_motion_s = None
        self.self_stops.append(self.fleet.model.time_s)
        log.info("%s: motion timeout, stopped by itself", self.name)

    #: The command set, by (DID, CID), as spherov2's Mini class numbers it (:mod:`~driftlab.drivers.virtual_commands`).
    COMMANDS: ClassVar[dict[tuple[int, int], Command]] = COMMANDS


class VirtualAdapter:
    """spherov2's adapter interface over a fleet's virtual toys (use :attr:`VirtualSpheroFleet.adapter`).

    Scanning finds the toys in range; constructing one connects to the toy at ``address``;
    notifications are delivered synchronously, on the thread that causes them.
    """

    fleet: ClassVar[VirtualSpheroFleet]

    @classmethod
    def scan_toys(cls, timeout: float = 5.0) -> list[VirtualDevice]:
        return cls.fleet.scan()

    @classmethod
    def scan_toy(cls, name: str, timeout: float = 5.0) -> VirtualDevice | None:
        return next((device for device in cls.fleet.scan() if device.name == name), None)

    def __init__(self, address: str) -> None:
        self._toy = self.fleet.by_address(address)
        self._link = self._toy.connect()

    def set_callback(self, uuid: str, callback: Callback) -> None:
        self._link.subscribe(uuid, callback)

    def write(self, uuid: str, data: bytes | bytearray) -> None:
        self._toy.write(self._link, uuid, bytes(data))

    def close(self) -> None:
        self._toy.disconnect(self._link)


@dataclass
class _Clock:
    thread: threading.Thread
    stop: threading.Event = field(default_factory=threading.Event)


class VirtualSpheroFleet:
    """N virtual Spheros moved by one :class:`SpheroModel` (toy ``i`` is robot ``i``).

    Args:
        model: the robots; the fleet steps it (:meth:`step` or :meth:`start_clock`), nobody else.
        names: the advertised names, one per robot, unique, each starting with a prefix of
            :data:`NAME_PREFIXES` (``SM-`` a Mini, ``SK-`` a SPRK+, ``Sphero-`` a Sphero 2.0;
            default ``SM-0000``, ``SM-0001``, …).
        response_delay_s: the initial per-command latency of every toy (default
            :data:`RESPONSE_DELAY_S`, a BLE connection interval; 0: answered at once).

    Use it as a context manager or call :meth:`close`: that stops the clock and drops the links.
    """

    def __init__(self, model: SpheroModel, names: Sequence[str] | None = None, *,
                 response_delay_s: float = RESPONSE_DELAY_S) -> None:
        names = [f"{NAME_PREFIX}{i:04X}" for i in range(model.n_robots)] if names is None else list(names)
        if len(names) != model.n_robots:
            raise DriftlabError(f"need one name per robot ({model.n_robots}), got {len(names)}")
        if len(set(names)) != len(names):
            raise DriftlabError(f"virtual Sphero names must be unique, got {names}")
        for name in names:
            api_version(name)
        check_number("response_delay_s", response_delay_s, low=0.0, unit="s")
        self.model = model
        self.response_delay_s = float(response_delay_s)
        #: Guards the model: held while a command executes and while the model steps.
        self.lock = threading.RLock()
        self.toys = tuple(
            VirtualSphero(self, i, name, f"00:00:5E:00:{i >> 8:02X}:{i & 0xFF:02X}") for i, name in enumerate(names)
        )
        #: An adapter class bound to this fleet, for spherov2 (``find_toy(adapter=fleet.adapter)``).
        self.adapter: type[VirtualAdapter] = type("VirtualAdapter", (VirtualAdapter,), {"fleet": self})
        self._clock: _Clock | None = None

    def toy(self, name: str) -> VirtualSphero:
        """The toy advertised as ``name``; DriftlabError if there is none."""
        for toy in self.toys:
            if toy.name == name:
                return toy
        raise DriftlabError(f"unknown robot {name!r}, expected one of {', '.join(t.name for t in self.toys)}")

    def by_address(self, address: str) -> VirtualSphero:
        """The toy at ``address``; ConnectionError if there is none (as a radio would fail)."""
        for toy in self.toys:
            if toy.device.address == address:
                return toy
        raise ConnectionError(f"no virtual Sphero at address {address!r}")

    def scan(self) -> list[VirtualDevice]:
        """The devices in range, as a BLE scan would find them."""
        return [toy.device for toy in self.toys if toy.in_range]

    # -- time ---------------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance the model by ``dt_s`` simulated seconds (then send battery notifications).

        A toy whose motion timeout expires within the step stops at that very model time (the
        step is split there).
        """
        with self.lock:
            end, remaining = self.model.time_s + dt_s, dt_s
            while True:
                due = [(at, toy) for toy in self.toys if (at := toy._timeout_at()) is not None and at <= end]
                if not due:
                    break
                at, toy = min(due, key=lambda d: d[0])
                if at > self.model.time_s:
                    self.model.step(at - self.model.time_s)
                    remaining = end - self.model.time_s
                toy._stop_itself()
            if remaining > 0:
                self.model.step(remaining)  # the whole dt_s when no timeout split it: bit-exact stepping
            for toy in self.toys:
                toy._check_battery()

    def start_clock(self, tick_s: float = 0.02) -> None:
        """Step the model in real time on a background thread, every ``tick_s`` by the elapsed time."""
        if self._clock is not None:
            raise DriftlabError("the fleet's clock is already running")
        check_number("tick_s", tick_s, low=0.0, low_open=True, unit="s")
        clock = _Clock(threading.Thread(target=lambda: self._run_clock(clock, tick_s), name="virtual-sphero-clock",
                                        daemon=True))
        self._clock = clock
        clock.thread.start()

    def _run_clock(self, clock: _Clock, tick_s: float) -> None:
        last = time.monotonic()
        while not clock.stop.wait(tick_s):
            now = time.monotonic()
            self.step(now - last)
            last = now

    def stop_clock(self) -> None:
        """Stop the real-time clock (no-op if it is not running)."""
        clock, self._clock = self._clock, None
        if clock is not None:
            clock.stop.set()
            clock.thread.join()

    def close(self) -> None:
        """Stop the clock and drop every link."""
        self.stop_clock()
        for toy in self.toys:
            toy.release()
            toy.drop_link()

    def __enter__(self) -> VirtualSpheroFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""The virtual Sphero: emulated Sphero Minis that spherov2's own client code drives.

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

What a toy emulates.  It is a **Sphero Mini** (names ``SM-…``, so spherov2's scanner makes it a
``spherov2.toy.mini.Mini``; the Mini speaks the v2 protocol without target ids and has the main
RGB LED and the back "aiming" LED of the thesis's Sphero 2.0).  Over GATT it offers the v2 API
characteristic :data:`API_CHARACTERISTIC` (commands written, responses notified in 20-byte
chunks, the BLE payload at the default MTU) and the anti-DoS characteristic
:data:`ANTI_DOS_CHARACTERISTIC` (the Mini's handshake string is recorded).  Packets are decoded
with :mod:`driftlab.drivers.packet` (a malformed packet is dropped and recorded in
:attr:`VirtualSphero.rejected`, as a toy cannot answer what it cannot parse).  Each command
is recorded on receipt (:meth:`VirtualSphero.received`), then, after the optional per-command
delay or hold (link-latency emulation), executed and answered with a response echoing DID, CID
and SEQ, when the FLAGS ask for one.  Commands executed:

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
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, ClassVar, NamedTuple, Sequence

import numpy as np

from driftlab.drivers.packet import Deframer, ErrorCode, Flags, Packet, PacketError, decode, encode
from driftlab.errors import DriftlabError
from driftlab.robot.model import SpheroModel

log = logging.getLogger(__name__)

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
#: The Mini's LEDs in the order of their bit in the 16-bit LED mask.
MINI_LEDS = ("aiming", "body_red", "body_green", "body_blue", "user_body_red", "user_body_green", "user_body_blue")
#: Emulated battery voltage: linear in the model's charge, from empty to full (a 1-cell LiPo).
BATTERY_EMPTY_V, BATTERY_FULL_V = 3.5, 4.2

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
    error: ErrorCode  #: the error code the toy answers with


class _Reject(Exception):
    def __init__(self, code: ErrorCode) -> None:
        super().__init__(code.name)
        self.code = code


def _fields(fmt: str, names: str = "") -> Callable[[bytes], dict[str, int]]:
    """A parser of fixed-layout big-endian DATA into named integers."""
    keys, size = names.split(), struct.calcsize(fmt)

    def parse(data: bytes) -> dict[str, int]:
        if len(data) != size:
            raise _Reject(ErrorCode.BAD_DATA_LENGTH)
        return dict(zip(keys, struct.unpack(fmt, data)))

    return parse


def _any_data(data: bytes) -> dict[str, int]:
    return {}


def _drive_args(data: bytes) -> dict[str, int]:
    args = _fields(">BHB", "speed heading flags")(data)
    if args["heading"] > 359:
        raise _Reject(ErrorCode.BAD_PARAMETER_VALUE)
    return args


def _led_args(data: bytes) -> dict[str, int]:
    if len(data) < 2:
        raise _Reject(ErrorCode.BAD_DATA_LENGTH)
    mask, values = int.from_bytes(data[:2], "big"), data[2:]
    if mask >> len(MINI_LEDS):
        raise _Reject(ErrorCode.BAD_PARAMETER_VALUE)
    leds = [name for bit, name in enumerate(MINI_LEDS) if mask >> bit & 1]
    if len(values) != len(leds):
        raise _Reject(ErrorCode.BAD_DATA_LENGTH)
    return dict(zip(leds, values))


def _not_implemented(data: bytes) -> dict[str, int]:
    raise _Reject(ErrorCode.NOT_YET_IMPLEMENTED)


@dataclass(frozen=True)
class _Command:
    name: str
    parse: Callable[[bytes], dict[str, int]]
    execute: Callable[[VirtualSphero, dict[str, int], bytes], bytes]


@dataclass(frozen=True)
class _Pending:
    """A received command waiting for the toy's firmware thread."""

    packet: Packet
    command: _Command | None
    args: dict[str, int]
    error: ErrorCode


class _Link:
    """One central's connection to a toy: its callbacks, partial packet and command queue.

    Commands are processed in order on the link's own thread (the toy's "firmware"), so a GATT
    write returns at once, as a BLE write is acknowledged before the toy answers the command.
    :meth:`end` (called by the toy under its lock) stops that thread; queued commands are lost.
    """

    def __init__(self, toy: VirtualSphero, on_drop: Callable[[], None] | None) -> None:
        self.deframer = Deframer()
        self.alive = True
        self.on_drop = on_drop
        self._callbacks: list[Callback] = []
        self._send = threading.Lock()  # one packet's chunks are never interleaved with another's
        self._queue: queue.SimpleQueue[_Pending | None] = queue.SimpleQueue()
        threading.Thread(target=toy._process, args=(self,), name=f"{toy.name}-firmware", daemon=True).start()

    def subscribe(self, uuid: str, callback: Callback) -> None:
        if uuid.lower() != API_CHARACTERISTIC:
            raise ValueError(f"characteristic {uuid} does not notify")
        self._callbacks.append(callback)

    def notify(self, packet: Packet) -> None:
        wire = encode(packet)
        with self._send:
            for start in range(0, len(wire), NOTIFY_CHUNK_BYTES):
                for callback in list(self._callbacks):
                    if self.alive:
                        callback(API_CHARACTERISTIC, bytearray(wire[start : start + NOTIFY_CHUNK_BYTES]))

    def submit(self, pending: _Pending) -> None:
        self._queue.put(pending)

    def next(self) -> _Pending | None:
        """The next command to process, or None once the link has ended."""
        pending = self._queue.get()
        return pending if self.alive else None

    def end(self) -> None:
        self.alive = False
        self._queue.put(None)


def _acknowledge(toy: VirtualSphero, args: dict[str, int], data: bytes) -> bytes:
    """Accepted configuration without emulated effect."""
    return b""


class VirtualSphero:
    """One emulated Sphero Mini, robot ``index`` of its fleet's model (see the module docstring).

    Made by :class:`VirtualSpheroFleet`; tests and logs read its state and records, and steer
    its radio with :attr:`response_delay_s`, :meth:`hold`/:meth:`release`, :meth:`drop_link`
    and :attr:`in_range`.
    """

    def __init__(self, fleet: VirtualSpheroFleet, index: int, name: str, address: str) -> None:
        self.fleet = fleet
        self.index = index
        self.device = VirtualDevice(name, address)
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
        self._battery_notify = False
        self._last_battery_state = self._battery_state_now()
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
        if uuid == ANTI_DOS_CHARACTERISTIC:
            self.anti_dos_written = bytes(data)
        elif uuid == API_CHARACTERISTIC:
            for frame in link.deframer.feed(data):
                self._receive(link, frame)
        else:
            raise ValueError(f"virtual Sphero {self.name} has no writable characteristic {uuid}")

    # -- packets ------------------------------------------------------------------------------

    def _receive(self, link: _Link, frame: bytes) -> None:
        """Decode and record one frame on receipt, and queue it for the firmware thread."""
        try:
            packet = decode(frame)
        except PacketError as e:
            with self._cond:
                self._rejected.append(str(e))
            log.warning("%s: dropped a malformed packet: %s", self.name, e)
            return
        if packet.is_response:
            log.warning("%s: ignored a response packet (DID %d, CID %d)", self.name, packet.did, packet.cid)
            return
        command = self.COMMANDS.get((packet.did, packet.cid))
        args: dict[str, int] = {}
        if command is None:
            known_device = any(did == packet.did for did, _ in self.COMMANDS)
            error = ErrorCode.BAD_COMMAND_ID if known_device else ErrorCode.BAD_DEVICE_ID
        else:
            try:
                args, error = command.parse(packet.data), ErrorCode.SUCCESS
            except _Reject as r:
                error = r.code
        name = command.name if command else "unknown"
        log.debug("%s: received %s seq %d %s -> %s", self.name, name, packet.seq, args, error.name)
        with self._cond:
            self._commands.append(
                ReceivedCommand(self.fleet.model.time_s, packet.did, packet.cid, packet.seq, name, args, packet.data, error)
            )
        link.submit(_Pending(packet, command, args, error))

    def _process(self, link: _Link) -> None:
        """The firmware thread of one link: after the emulated latency, execute and answer."""
        while (pending := link.next()) is not None:
            self._wait_for_link(link)
            if not link.alive:
                return
            packet, answer = pending.packet, b""
            if pending.command is not None and pending.error == ErrorCode.SUCCESS:
                with self.fleet.lock:
                    answer = pending.command.execute(self, pending.args, packet.data)
            failed = pending.error != ErrorCode.SUCCESS
            if packet.flags & Flags.REQUESTS_RESPONSE or (packet.flags & Flags.REQUESTS_ONLY_ERROR_RESPONSE and failed):
                link.notify(packet.response(pending.error, answer))

    def _wait_for_link(self, link: _Link) -> None:
        """The emulated latency: the per-command delay, and any hold (ends early if the link drops)."""
        deadline = time.monotonic() + self.response_delay_s
        with self._cond:
            while link.alive and (self._held or time.monotonic() < deadline):
                self._cond.wait(None if self._held else deadline - time.monotonic())

    def _notify(self, did: int, cid: int, data: bytes) -> None:
        link = self._link
        if link is not None:
            link.notify(Packet(0, did, cid, NOTIFICATION_SEQ, data))

    # -- commands (run under the fleet's lock) ------------------------------------------------

    def _mask(self) -> np.ndarray:
        mask = np.zeros(self.fleet.model.n_robots, dtype=bool)
        mask[self.index] = True
        return mask

    def _drive_with_heading(self, args: dict[str, int], data: bytes) -> bytes:
        reverse = args["flags"] & 0x01
        self.fleet.model.roll((args["heading"] + 180 * reverse) % 360, args["speed"], self._mask())
        return b""

    def _reset_yaw(self, args: dict[str, int], data: bytes) -> bytes:
        self.fleet.model.reset_heading(self._mask())
        return b""

    def _set_leds(self, args: dict[str, int], data: bytes) -> bytes:
        self.leds.update(args)
        return b""

    def _wake(self, args: dict[str, int], data: bytes) -> bytes:
        self.awake = True
        return b""

    def _sleep(self, args: dict[str, int], data: bytes) -> bytes:
        self.awake = False
        self.fleet.model.stop(self._mask())
        return b""

    def _battery_state_now(self) -> int:
        """BatteryStates OK (3), LOW (4) or CRITICAL (5) from the model."""
        model = self.fleet.model
        return 3 if model.battery_charged[self.index] else 4 if model.battery_alive[self.index] else 5

    def _battery_voltage(self, args: dict[str, int], data: bytes) -> bytes:
        fraction = self.fleet.model.battery_fraction[self.index]
        volts = BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * fraction
        return round(100 * volts).to_bytes(2, "big")

    def _battery_state(self, args: dict[str, int], data: bytes) -> bytes:
        return bytes([self._battery_state_now()])

    def _battery_percentage(self, args: dict[str, int], data: bytes) -> bytes:
        return bytes([round(100 * self.fleet.model.battery_fraction[self.index])])

    def _battery_voltage_state(self, args: dict[str, int], data: bytes) -> bytes:
        """BatteryVoltageStates OK (1), LOW (2) or CRITICAL (3)."""
        return bytes([self._battery_state_now() - 2])

    def _enable_battery_notify(self, args: dict[str, int], data: bytes) -> bytes:
        self._battery_notify = bool(args["enable"])
        return b""

    def _check_battery(self) -> None:
        """After a model step: notify a change of battery state if the central asked for it."""
        state = self._battery_state_now()
        if state != self._last_battery_state:
            self._last_battery_state = state
            if self._battery_notify:
                self._notify(0x13, 0x06, bytes([state]))

    def _ping(self, args: dict[str, int], data: bytes) -> bytes:
        return data

    def _api_version(self, args: dict[str, int], data: bytes) -> bytes:
        return bytes([2, 0])

    def _bluetooth_name(self, args: dict[str, int], data: bytes) -> bytes:
        return self.name.encode("ascii") + b"\0"

    #: The command set, by (DID, CID), as spherov2's Mini class numbers it.
    COMMANDS: ClassVar[dict[tuple[int, int], _Command]] = {
        (0x10, 0x00): _Command("ping", _any_data, _ping),
        (0x10, 0x01): _Command("get_api_protocol_version", _fields(""), _api_version),
        (0x13, 0x00): _Command("enter_deep_sleep", _fields(">B", "seconds"), _sleep),
        (0x13, 0x01): _Command("sleep", _fields(""), _sleep),
        (0x13, 0x03): _Command("get_battery_voltage", _fields(""), _battery_voltage),
        (0x13, 0x04): _Command("get_battery_state", _fields(""), _battery_state),
        (0x13, 0x05): _Command("enable_battery_state_changed_notify", _fields(">B", "enable"), _enable_battery_notify),
        (0x13, 0x0D): _Command("wake", _fields(""), _wake),
        (0x13, 0x10): _Command("get_battery_percentage", _fields(""), _battery_percentage),
        (0x13, 0x17): _Command("get_battery_voltage_state", _fields(""), _battery_voltage_state),
        (0x16, 0x01): _Command("set_raw_motors", _not_implemented, _acknowledge),
        (0x16, 0x06): _Command("reset_yaw", _fields(""), _reset_yaw),
        (0x16, 0x07): _Command("drive_with_heading", _drive_args, _drive_with_heading),
        (0x16, 0x0C): _Command("set_stabilization", _fields(">B", "index"), _acknowledge),
        (0x18, 0x00): _Command("set_sensor_streaming_mask", _fields(">HBI", "interval count mask"), _acknowledge),
        (0x18, 0x0C): _Command("set_extended_sensor_streaming_mask", _fields(">I", "mask"), _acknowledge),
        (0x18, 0x0F): _Command("enable_gyro_max_notify", _fields(">B", "enable"), _acknowledge),
        (0x18, 0x11): _Command(
            "configure_collision_detection", _fields(">6B", "method x_threshold y_threshold x_speed y_speed dead_time"), _acknowledge
        ),
        (0x18, 0x13): _Command("reset_locator_x_and_y", _fields(""), _acknowledge),
        (0x18, 0x14): _Command("enable_collision_detected_notify", _fields(">B", "enable"), _acknowledge),
        (0x18, 0x17): _Command("set_locator_flags", _fields(">B", "flags"), _acknowledge),
        (0x19, 0x04): _Command("get_bluetooth_name", _fields(""), _bluetooth_name),
        (0x1A, 0x0E): _Command("set_all_leds_with_16_bit_mask", _led_args, _set_leds),
        (0x1A, 0x19): _Command("start_idle_led_animation", _fields(""), _acknowledge),
    }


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
    """N virtual Sphero Minis moved by one :class:`SpheroModel` (toy ``i`` is robot ``i``).

    Args:
        model: the robots; the fleet steps it (:meth:`step` or :meth:`start_clock`), nobody else.
        names: the advertised names, one per robot, each starting with ``"SM-"`` (default
            ``SM-0000``, ``SM-0001``, …).
        response_delay_s: the initial per-command latency of every toy.

    Use it as a context manager or call :meth:`close`: that stops the clock and drops the links.
    """

    def __init__(self, model: SpheroModel, names: Sequence[str] | None = None, *, response_delay_s: float = 0.0) -> None:
        names = [f"{NAME_PREFIX}{i:04X}" for i in range(model.n_robots)] if names is None else list(names)
        if len(names) != model.n_robots:
            raise DriftlabError(f"need one name per robot ({model.n_robots}), got {len(names)}")
        if len(set(names)) != len(names) or not all(n.startswith(NAME_PREFIX) for n in names):
            raise DriftlabError(f"virtual Sphero names must be unique and start with {NAME_PREFIX!r}, got {names}")
        if not response_delay_s >= 0:
            raise DriftlabError(f"response_delay_s must be >= 0 seconds, got {response_delay_s!r}")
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
        """Advance the model by ``dt_s`` simulated seconds (then send battery notifications)."""
        with self.lock:
            self.model.step(dt_s)
            for toy in self.toys:
                toy._check_battery()

    def start_clock(self, tick_s: float = 0.02) -> None:
        """Step the model in real time on a background thread, every ``tick_s`` by the elapsed time."""
        if self._clock is not None:
            raise DriftlabError("the fleet's clock is already running")
        if not tick_s > 0:
            raise DriftlabError(f"tick_s must be > 0 seconds, got {tick_s!r}")
        clock = _Clock(threading.Thread(target=lambda: self._run_clock(clock, tick_s), name="virtual-sphero-clock", daemon=True))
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

"""Sphero API v2 packets: encoding, decoding and framing of a byte stream.

Written from the protocol description in Sphero's "API documents"
(sdk.sphero.com/documentation/api-documents, "Packet Structure"), cross-checked against the
packets spherov2's client sends.  One packet on the wire::

    SOP  FLAGS  [TID]  [SID]  DID  CID  SEQ  [ERR]  DATA…  CHK  EOP

- ``SOP`` = 0x8D and ``EOP`` = 0xD8 delimit a packet and appear nowhere else in it.
- ``FLAGS`` (:class:`Flags`): response or command, whether a response is wanted, and whether
  the optional target id ``TID`` and source id ``SID`` bytes follow (each a port nibble and a
  node nibble; a response swaps them).
- ``DID``/``CID``: device (command group) and command id; ``SEQ``: the sender's sequence
  number, echoed by the response so the sender can pair them.
- ``ERR`` (:class:`ErrorCode`): in responses only, the result of the command.
- ``CHK``: the bitwise complement of the byte sum of ``FLAGS`` … ``DATA`` (unescaped),
  ``0xFF − (sum mod 256)``.
- Escaping, applied to every byte between ``SOP`` and ``EOP`` (checksum included): the three
  special bytes ``ESC`` = 0xAB, 0x8D and 0xD8 are sent as ``ESC`` followed by the byte with
  bits 0x88 cleared (0x23, 0x05, 0x50); the decoder sets them again.

Not supported: extended flags (bit 0x80, a second flags byte), which neither spherov2 nor the
toys it drives use; such a packet is rejected with :class:`PacketError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

SOP = 0x8D
EOP = 0xD8
ESC = 0xAB
#: The bits the escape clears from a special byte and the decoder sets again.
ESCAPE_MASK = 0x88
SPECIAL_BYTES = frozenset((SOP, EOP, ESC))


class Flags(IntFlag):
    """The FLAGS byte of a packet."""

    IS_RESPONSE = 0x01
    REQUESTS_RESPONSE = 0x02
    REQUESTS_ONLY_ERROR_RESPONSE = 0x04
    IS_ACTIVITY = 0x08  # the command resets the toy's inactivity timeout
    HAS_TARGET_ID = 0x10
    HAS_SOURCE_ID = 0x20
    EXTENDED_FLAGS = 0x80


class ErrorCode(IntEnum):
    """The ERR byte of a response."""

    SUCCESS = 0x00
    BAD_DEVICE_ID = 0x01
    BAD_COMMAND_ID = 0x02
    NOT_YET_IMPLEMENTED = 0x03
    COMMAND_IS_RESTRICTED = 0x04
    BAD_DATA_LENGTH = 0x05
    COMMAND_FAILED = 0x06
    BAD_PARAMETER_VALUE = 0x07
    BUSY = 0x08
    BAD_TARGET_ID = 0x09
    TARGET_UNAVAILABLE = 0x0A


class PacketError(ValueError):
    """A byte sequence that is not a well-formed Sphero v2 packet (framing, escaping, checksum)."""


@dataclass(frozen=True)
class Packet:
    """One decoded packet.

    ``flags`` is the whole FLAGS byte; ``tid``/``sid`` must be given exactly when their flag
    bit is set, and ``err`` exactly when the packet is a response.
    """

    flags: int
    did: int
    cid: int
    seq: int
    data: bytes = b""
    tid: int | None = None
    sid: int | None = None
    err: int | None = None

    def __post_init__(self) -> None:
        for name in ("flags", "did", "cid", "seq", "tid", "sid", "err"):
            value = getattr(self, name)
            if value is not None and not 0 <= value <= 0xFF:
                raise PacketError(f"{name} must be a byte (0-255), got {value!r}")
        pairs = (("tid", Flags.HAS_TARGET_ID), ("sid", Flags.HAS_SOURCE_ID), ("err", Flags.IS_RESPONSE))
        for name, flag in pairs:
            if (getattr(self, name) is not None) != bool(self.flags & flag):
                raise PacketError(f"{name} must be given exactly when flag {flag.name} is set")
        if self.flags & Flags.EXTENDED_FLAGS:
            raise PacketError("extended flags are not supported")
        object.__setattr__(self, "data", bytes(self.data))

    @property
    def is_response(self) -> bool:
        return bool(self.flags & Flags.IS_RESPONSE)

    def response(self, err: int = ErrorCode.SUCCESS, data: bytes = b"") -> Packet:
        """The response to this command: same DID, CID and SEQ, target and source swapped."""
        flags = Flags.IS_RESPONSE
        if self.sid is not None:
            flags |= Flags.HAS_TARGET_ID
        if self.tid is not None:
            flags |= Flags.HAS_SOURCE_ID
        return Packet(int(flags), self.did, self.cid, self.seq, data, tid=self.sid, sid=self.tid, err=int(err))


def checksum(body: bytes | bytearray) -> int:
    """The CHK byte of the unescaped bytes FLAGS … DATA: ``0xFF − (sum mod 256)``."""
    return 0xFF - (sum(body) & 0xFF)


def encode(packet: Packet) -> bytes:
    """The packet as sent on the wire: SOP, escaped body and checksum, EOP."""
    body = bytearray([packet.flags])
    body.extend(b for b in (packet.tid, packet.sid) if b is not None)
    body.extend((packet.did, packet.cid, packet.seq))
    if packet.err is not None:
        body.append(packet.err)
    body.extend(packet.data)
    body.append(checksum(body))
    wire = bytearray([SOP])
    for b in body:
        wire.extend((ESC, b & ~ESCAPE_MASK) if b in SPECIAL_BYTES else (b,))
    wire.append(EOP)
    return bytes(wire)


def _unescape(escaped: bytes) -> bytearray:
    body = bytearray()
    pending_escape = False
    for b in escaped:
        if b in (SOP, EOP):
            raise PacketError(f"unescaped special byte 0x{b:02X} inside a packet")
        if pending_escape:
            original = b | ESCAPE_MASK
            if original not in SPECIAL_BYTES:
                raise PacketError(f"invalid escape sequence 0x{ESC:02X} 0x{b:02X}")
            body.append(original)
            pending_escape = False
        elif b == ESC:
            pending_escape = True
        else:
            body.append(b)
    if pending_escape:
        raise PacketError("packet ends in the middle of an escape sequence")
    return body


def decode(frame: bytes) -> Packet:
    """The packet of one complete frame (SOP … EOP); PacketError if it is malformed."""
    if len(frame) < 2 or frame[0] != SOP or frame[-1] != EOP:
        raise PacketError("a packet must start with SOP 0x8D and end with EOP 0xD8")
    body = _unescape(frame[1:-1])
    if not body:
        raise PacketError("empty packet")
    *content, chk = body
    if checksum(bytes(content)) != chk:
        raise PacketError(f"bad checksum 0x{chk:02X}, expected 0x{checksum(bytes(content)):02X}")
    flags = content[0]
    header = [Flags.HAS_TARGET_ID, Flags.HAS_SOURCE_ID]
    n_header = 1 + sum(bool(flags & f) for f in header) + 3 + bool(flags & Flags.IS_RESPONSE)
    if len(content) < n_header:
        raise PacketError(f"packet too short: {len(content)} bytes before the checksum, need {n_header}")
    fields = iter(content[1:n_header])
    tid = next(fields) if flags & Flags.HAS_TARGET_ID else None
    sid = next(fields) if flags & Flags.HAS_SOURCE_ID else None
    did, cid, seq = next(fields), next(fields), next(fields)
    err = next(fields) if flags & Flags.IS_RESPONSE else None
    return Packet(flags, did, cid, seq, bytes(content[n_header:]), tid=tid, sid=sid, err=err)


class Deframer:
    """Splits a byte stream (e.g. 20-byte BLE writes) into complete frames SOP … EOP.

    Bytes outside a frame are dropped and counted in :attr:`discarded`; a new SOP inside an
    unfinished frame restarts the frame (the lost bytes are counted too).
    """

    def __init__(self) -> None:
        self._frame: bytearray | None = None
        self.discarded = 0

    def feed(self, chunk: bytes) -> list[bytes]:
        """The frames completed by ``chunk``, in order."""
        frames = []
        for b in chunk:
            if b == SOP:
                if self._frame is not None:
                    self.discarded += len(self._frame)
                self._frame = bytearray([SOP])
            elif self._frame is None:
                self.discarded += 1
            else:
                self._frame.append(b)
                if b == EOP:
                    frames.append(bytes(self._frame))
                    self._frame = None
        return frames

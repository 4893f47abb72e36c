"""MAVLink FTP (FILE_TRANSFER_PROTOCOL), answered at once with a refusal: this vehicle has no file system.

Ground stations that fetch the parameters by FTP first (MAVProxy asks for ``@PARAM/param.pck``) then fall
back to the parameter protocol straight away instead of after their FTP timeout. Every request addressed
to this vehicle gets one reply in the same payload layout (mavlink.io "File Transfer Protocol": seq u16,
session u8, opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8, offset u32, data): the
request's seq + 1, its session and opcode as ``req_opcode``; TerminateSession and ResetSessions are
acknowledged (there is nothing to close), everything else is a NAK whose one data byte says why:
FileNotFound for OpenFileRO (of any path), UnknownCommand otherwise. AUTOPILOT_VERSION does not claim FTP.
"""

from __future__ import annotations

import struct

from autopilot.interface.mavlink import dialect as d

from .param_protocol import addressed_to

HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN = 251
OP_TERMINATE_SESSION, OP_RESET_SESSIONS, OP_OPEN_FILE_RO = 1, 2, 4
OP_ACK, OP_NAK = 128, 129
ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 7, 10


def reply(msg, sysid: int, compid: int) -> list:
    """The FILE_TRANSFER_PROTOCOL answer to ``msg`` (empty when it is not addressed to this vehicle, is
    itself a reply, or is too short to carry a header)."""
    if msg.get_type() != "FILE_TRANSFER_PROTOCOL" or not addressed_to(msg, sysid, compid):
        return []
    raw = bytes(msg.payload)
    if len(raw) < HEADER.size:
        return []
    seq, session, opcode = HEADER.unpack_from(raw)[:3]
    if opcode in (OP_ACK, OP_NAK):
        return []
    if opcode in (OP_TERMINATE_SESSION, OP_RESET_SESSIONS):
        body = HEADER.pack((seq + 1) & 0xFFFF, session, OP_ACK, 0, opcode, 0, 0, 0)
    else:
        err = ERR_FILE_NOT_FOUND if opcode == OP_OPEN_FILE_RO else ERR_UNKNOWN_COMMAND
        body = HEADER.pack((seq + 1) & 0xFFFF, session, OP_NAK, 1, opcode, 0, 0, 0) + bytes([err])
    payload = list(body.ljust(PAYLOAD_LEN, b"\0"))
    return [d.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), payload)]

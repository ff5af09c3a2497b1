"""MAVLink FTP, the part fwswarm speaks: a NAK for every request.

MAVProxy and QGroundControl first try to fetch parameters over MAVLink FTP (FILE_TRANSFER_PROTOCOL);
an endpoint without a file system answers NAK at once so that they fall back to PARAM_REQUEST_LIST
instead of waiting for a timeout. Used by the simulated autopilots and by the group controllers.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mav

__all__ = ["ftp_nak", "FTP_NAK", "FTP_ERR_FILE_NOT_FOUND", "FTP_ERR_UNKNOWN_COMMAND"]

FTP_NAK = 129
FTP_ERR_FILE_NOT_FOUND = 10
FTP_ERR_UNKNOWN_COMMAND = 7
_FILE_OPCODES = (3, 4, 6, 7)  # ListDirectory, OpenFileRO, CreateFile, OpenFileWO


def ftp_nak(msg: Any) -> Any:
    """The NAK answering a FILE_TRANSFER_PROTOCOL request ``msg`` (file not found / unknown command)."""
    p = list(msg.payload)
    seq = (p[0] | (p[1] << 8)) + 1
    opcode = p[3]
    err = FTP_ERR_FILE_NOT_FOUND if opcode in _FILE_OPCODES else FTP_ERR_UNKNOWN_COMMAND
    out = [seq & 0xFF, (seq >> 8) & 0xFF, p[2], FTP_NAK, 1, opcode, 0, 0, 0, 0, 0, 0, err]
    out += [0] * (251 - len(out))
    return mav.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), out)

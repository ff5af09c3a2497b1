"""A group controller's gains and flags as MAVLink parameters (sans-I/O PARAM_* server).

Every numeric or boolean field of :class:`swarm.params.LawParams` (prefix ``L_``) and
:class:`swarm.params.OlfatiParams` (prefix ``O_``) is a REAL32 parameter, plus ``C_SP_TIMEOUT`` (the
GUID_SP_TIMEOUT the controller sets on its aircraft, s). Names longer than MAVLink's 16 characters are
shortened word by word (``body_margin_obstacle`` -> ``L_BOD_MAR_OBS``); :func:`param_names` lists them
all and docs/protocol.md has the table. A PARAM_SET that the parameter classes reject (their own
validation) is answered with the unchanged value; an accepted one takes effect at the next control step
(``version`` changes, the controller re-packs its kernel parameters).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

from pymavlink.dialects.v20 import common as mav

from gcs.mission.schema import Mission

__all__ = ["ParamTable", "param_names"]

log = logging.getLogger(__name__)


def _short(prefix: str, field: str) -> str:
    name = prefix + field.upper()
    if len(name) <= 16:
        return name
    parts = field.upper().split("_")
    for width in (4, 3, 2):
        name = prefix + "_".join(p[:width] for p in parts)
        if len(name) <= 16:
            return name
    return name[:16]


def _numeric_fields(obj: Any) -> list[str]:
    out = []
    for f in dataclasses.fields(obj):
        val = getattr(obj, f.name)
        if isinstance(val, (bool, int, float)) and not isinstance(val, str):
            out.append(f.name)
    return out


def param_names(mission: Mission) -> dict[str, tuple[str, str]]:
    """MAVLink parameter name -> (section ``law`` / ``baseline`` / ``controller``, field name)."""
    out: dict[str, tuple[str, str]] = {}
    for section, prefix, obj in (("law", "L_", mission.law), ("baseline", "O_", mission.baseline)):
        for name in _numeric_fields(obj):
            pid = _short(prefix, name)
            if pid in out:
                raise AssertionError(f"parameter name clash: {pid} for {section}.{name} and {out[pid]}")
            out[pid] = (section, name)
    out["C_SP_TIMEOUT"] = ("controller", "sp_timeout")
    return out


class ParamTable:
    """The parameters of one controller, backed by the live parameter objects.

    Attributes:
        law, baseline: the current :class:`LawParams` / :class:`OlfatiParams`.
        sp_timeout: GUID_SP_TIMEOUT set on the aircraft (s).
        version: incremented by every accepted PARAM_SET.
    """

    def __init__(self, mission: Mission, sp_timeout: float = 1.0) -> None:
        self.law = mission.law
        self.baseline = mission.baseline
        self.sp_timeout = sp_timeout
        self.version = 0
        self.names = param_names(mission)
        self.order = list(self.names)

    def value(self, pid: str) -> float:
        """Current value of parameter ``pid`` as a float."""
        section, name = self.names[pid]
        if section == "controller":
            return float(self.sp_timeout)
        obj = self.law if section == "law" else self.baseline
        return float(getattr(obj, name))

    def set(self, pid: str, value: float) -> bool:
        """Set ``pid``; False (nothing changed) if unknown or rejected by the parameter class."""
        if pid not in self.names or not math.isfinite(value):
            return False
        section, name = self.names[pid]
        if section == "controller":
            if not value > 0:
                return False
            self.sp_timeout = float(value)
            self.version += 1
            return True
        obj: Any = self.law if section == "law" else self.baseline
        old = getattr(obj, name)
        new: Any = bool(value) if isinstance(old, bool) else (int(round(value)) if isinstance(old, int) else float(value))
        try:
            obj2: Any = dataclasses.replace(obj, **{name: new})
        except (ValueError, TypeError):
            return False
        if section == "law":
            self.law = obj2
        else:
            self.baseline = obj2
        self.version += 1
        return True

    def _value_msg(self, pid: str) -> Any:
        return mav.MAVLink_param_value_message(pid.encode(), self.value(pid), mav.MAV_PARAM_TYPE_REAL32,
                                               len(self.order), self.order.index(pid))

    def handle(self, msg: Any, sysid: int, compid: int) -> list[Any]:
        """Answer PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET addressed to (sysid, compid)."""
        name = msg.get_type()
        if int(getattr(msg, "target_system", 0)) not in (0, sysid) or int(getattr(msg, "target_component", 0)) not in (
                0, compid):
            return []
        if name == "PARAM_REQUEST_LIST":
            return [self._value_msg(p) for p in self.order]
        if name == "PARAM_REQUEST_READ":
            idx = int(msg.param_index)
            if idx >= 0:
                return [self._value_msg(self.order[idx])] if idx < len(self.order) else []
            pid = str(msg.param_id).rstrip("\x00")
            return [self._value_msg(pid)] if pid in self.names else []
        if name == "PARAM_SET":
            pid = str(msg.param_id).rstrip("\x00")
            if pid not in self.names:
                return []
            ok = self.set(pid, float(msg.param_value))
            log.info("PARAM_SET %s = %g %s", pid, float(msg.param_value), "accepted" if ok else "rejected")
            return [self._value_msg(pid)]
        return []

"""Every refused command says why in a STATUSTEXT; DO_CHANGE_SPEED is taken where ArduPlane takes it (issue 17, 2).

Sans-I/O: the core handles encoded-and-parsed messages as it does from the wire; every refusal (COMMAND_ACK
FAILED or DENIED, and SET_MODE's UNSUPPORTED) must come with a STATUSTEXT to the aircraft's peers whose text names
the reason. ArduPlane (``GCS_MAVLINK_Plane::handle_command_DO_CHANGE_SPEED``) takes DO_CHANGE_SPEED in GUIDED and
AUTO only (FAILED elsewhere: the failsafe and pilot modes ignore it); ``do_change_speed`` takes airspeed inside
[AIRSPEED_MIN, AIRSPEED_MAX] or -2 (back to the default) and says "Set airspeed".
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from vehicle_sim.autopilot import PlaneMode
from vehicle_sim.config import SimConfig
from vehicle_sim.core import AutopilotCore

PEER = ("127.0.0.1", 40001)
CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class Gcs:
    def __init__(self, **kw) -> None:
        kw.setdefault("initial_pos", np.array([[0.0, 0.0], [100.0, 0.0]]))
        kw.setdefault("initial_phi", np.zeros(2))
        self.core = AutopilotCore(SimConfig(count=2, base_port=0, **kw))
        self.enc, self.parser = Encoder(255, 190), Parser()

    def send(self, msg, i: int = 0) -> list:
        (m,) = self.parser.feed(self.enc.encode(msg))
        return self.core.handle_message(i, m, PEER, 0.0)

    def command(self, cmd: int, *params: float, i: int = 0) -> tuple[int, list[str]]:
        """COMMAND_LONG to aircraft ``i``: (its COMMAND_ACK result, the STATUSTEXTs it queued for its peers)."""
        p = [*params, *[0.0] * (7 - len(params))]
        (ack,) = [m for m in self.send(mav.MAVLink_command_long_message(i + 1, 1, cmd, 0, *p), i)
                  if m.get_type() == "COMMAND_ACK"]
        assert ack.command == cmd
        return ack.result, self.texts(i)

    def texts(self, i: int = 0) -> list[str]:
        out = []
        for k, m in self.core.drain_outbox():
            if m.get_type() == "STATUSTEXT" and k == i:
                out.append(m.text.decode() if isinstance(m.text, bytes) else m.text)
        return out


def _terminate(g: Gcs, i: int = 0) -> None:
    g.core.fleet.s.alive[i] = False  # what a collision leaves (the model removes the aircraft)
    g.texts(i)


def test_mode_change_on_a_terminated_aircraft_says_why() -> None:
    g = Gcs()
    _terminate(g)
    result, texts = g.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, PlaneMode.LOITER)
    assert result == mav.MAV_RESULT_FAILED
    assert texts == ["Mode LOITER refused: terminated (collision)"]
    # the deprecated SET_MODE message (older MAVProxy 'mode LOITER') alike
    (ack,) = g.send(mav.MAVLink_set_mode_message(1, CUSTOM, PlaneMode.RTL))
    assert ack.result == mav.MAV_RESULT_FAILED and g.texts() == ["Mode RTL refused: terminated (collision)"]
    # and LOITER_UNLIM / RTL commands
    assert g.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == (mav.MAV_RESULT_FAILED,
                                                            ["Mode RTL refused: terminated (collision)"])
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (mav.MAV_RESULT_FAILED,
                                                               ["Arm refused: terminated (collision)"])
    # the other aircraft is not affected and hears nothing
    assert g.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, PlaneMode.LOITER, i=1) == (mav.MAV_RESULT_ACCEPTED, [])


def test_every_refused_command_says_why() -> None:
    g = Gcs()
    refused = [  # (command, params, result, words the text must contain)
        (mav.MAV_CMD_DO_SET_MODE, (CUSTOM, 7), mav.MAV_RESULT_FAILED, "No such mode 7"),
        (mav.MAV_CMD_DO_SET_MODE, (0, 12), mav.MAV_RESULT_UNSUPPORTED, "CUSTOM_MODE"),
        (mav.MAV_CMD_COMPONENT_ARM_DISARM, (0,), mav.MAV_RESULT_FAILED, "in flight"),
        (mav.MAV_CMD_COMPONENT_ARM_DISARM, (3,), mav.MAV_RESULT_DENIED, "not 0 or 1"),
        (mav.MAV_CMD_DO_CHANGE_SPEED, (0, 55.0), mav.MAV_RESULT_FAILED, "not in"),
        (mav.MAV_CMD_DO_CHANGE_SPEED, (7, 0.6), mav.MAV_RESULT_FAILED, "Speed type"),
        (mav.MAV_CMD_GUIDED_CHANGE_SPEED, (3, 0.6), mav.MAV_RESULT_DENIED, "airspeed"),
        (mav.MAV_CMD_GUIDED_CHANGE_HEADING, (1, 400.0), mav.MAV_RESULT_DENIED, "Heading"),
        (mav.MAV_CMD_DO_REPOSITION, (-1, 0, 0, 0, 95.0, 8.0, 100.0), mav.MAV_RESULT_DENIED, "lat/lon"),
        (mav.MAV_CMD_MISSION_START, (2, 3), mav.MAV_RESULT_DENIED, "not supported"),
    ]
    for cmd, params, want, words in refused:
        for _ in range(10):  # 1 s apart: refused GUIDED_CHANGE_* (streamed setpoints) are said once a second
            g.core.step_frame()
        result, texts = g.command(cmd, *params)
        assert result == want, (cmd, params)
        assert len(texts) == 1 and words in texts[0], (cmd, params, texts)
    # a second identical refusal right away is answered again (no rate limit on command refusals)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, 7) == (mav.MAV_RESULT_FAILED, ["No such mode 7"])
    # guided-only commands outside GUIDED
    assert g.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, PlaneMode.LOITER)[0] == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90.0) == (mav.MAV_RESULT_FAILED,
                                                                      ["Guided heading refused: not in GUIDED"])
    assert g.command(mav.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 47.4, 8.5, 100.0) == (
        mav.MAV_RESULT_FAILED, ["Reposition refused: not in GUIDED"])


@pytest.mark.parametrize("mode, taken", [(PlaneMode.GUIDED, True), (PlaneMode.AUTO, True), (PlaneMode.LOITER, False),
                                         (PlaneMode.RTL, False), (PlaneMode.CIRCLE, False), (PlaneMode.MANUAL, False),
                                         (PlaneMode.FBWA, False), (PlaneMode.TAKEOFF, False)])
def test_do_change_speed_is_taken_in_guided_and_auto_only(mode: PlaneMode, taken: bool) -> None:
    g = Gcs()
    assert g.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, mode)[0] == mav.MAV_RESULT_ACCEPTED
    g.texts()
    s = g.core.fleet.s
    result, texts = g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 0.9, -1)
    if taken:
        assert result == mav.MAV_RESULT_ACCEPTED and texts == ["Set airspeed 0.9 m/s"]
        assert s.v_sp[0] == pytest.approx(0.9)
    else:
        assert result == mav.MAV_RESULT_FAILED
        assert texts == [f"Change speed refused in {mode.name}: GUIDED/AUTO only"]
        assert s.v_sp[0] != pytest.approx(0.9)


def test_do_change_speed_minus_two_returns_to_cruise() -> None:
    g = Gcs()
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 0.9)[0] == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, -2)[0] == mav.MAV_RESULT_ACCEPTED
    assert g.core.fleet.s.v_sp[0] == pytest.approx(g.core.fleet.params.get(0, "AIRSPEED_CRUISE"))


def test_streamed_guided_commands_are_refused_aloud_once_a_second() -> None:
    """GUIDED_CHANGE_* are setpoints the arduplane adapter streams every frame: to a broken-down aircraft they are
    FAILED every time, said once per simulated second (like rejected SET_POSITION_TARGET setpoints)."""
    g = Gcs(breakdown=((0, 0.0),))
    assert g.texts() == ["Breakdown: ignoring commands, flying east"]
    texts = []
    for _ in range(25):  # 2.5 s at 10 Hz
        result, t = g.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0.6)
        assert result == mav.MAV_RESULT_FAILED
        texts += t
        g.core.step_frame()
    assert texts == ["Guided speed refused: broken down"] * 3  # t = 0, 1.0, 2.0 s

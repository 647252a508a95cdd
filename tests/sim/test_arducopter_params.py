"""The simulated ArduCopter's parameters: ArduPilot's names and defaults, the lab's values of
docs/lab.md at boot, the SRn_* stream rates (issue 17)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mavlink_helpers import make_sim
from pymavlink.dialects.v20 import common as M

from mocapnav.sim.autopilot import ARDUPILOT_PARAMS, LAB_PARAMS, SimAutopilot
from mocapnav.sim.autopilot.telemetry import MSG_SYS_STATUS

GCS = ("127.0.0.1", 14551)
LAB_MD = Path(__file__).resolve().parents[2] / "docs" / "lab.md"


def _read(ap: SimAutopilot, name: str) -> float:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    data = mav.param_request_read_encode(1, 1, name.encode(), -1).pack(mav)
    out = ap.feed(data, GCS, 0.1)            # (a new client's heartbeat first)
    rx = M.MAVLink(None)
    (msg,) = rx.parse_buffer(out[-1][0])
    assert msg.param_id == name
    return msg.param_value


def _arducopter(**kw) -> SimAutopilot:
    return SimAutopilot(make_sim("ardupilot"), flavour="ardupilot", settle_s=0.0, **kw)


def test_defaults_are_ardupilots_and_the_lab_values_are_set_at_boot() -> None:
    ap = _arducopter()
    # ArduPilot's own defaults where the lab sets nothing (cast to float on the wire)
    assert _read(ap, "LAND_SPEED") == 50                 # cm/s
    assert _read(ap, "PILOT_TKOFF_ALT") == 0
    assert _read(ap, "WPNAV_SPEED_UP") == 250
    assert _read(ap, "FS_EKF_ACTION") == 1
    assert _read(ap, "SR0_EXT_STAT") == 0
    # docs/lab.md's values (the simulated vehicle boots with them)
    assert _read(ap, "VISO_TYPE") == 1 and _read(ap, "EK3_SRC1_VELXY") == 0
    assert _read(ap, "GPS1_TYPE") == 0 and _read(ap, "COMPASS_USE") == 0
    # the speeds drive the model
    p = ap.sim.vehicle.p
    assert (p.land_speed_mps, p.v_max_up_mps, p.v_max_down_mps) == pytest.approx(
        (0.5, 2.5, 1.5))


def test_every_parameter_docs_lab_names_for_ardupilot_is_in_the_table() -> None:
    text = LAB_MD.read_text()
    section = text[text.index("**ArduPilot** (ArduCopter, GUIDED)"):]
    section = section[:section.index("\n\n", section.index("| parameter"))]
    names = set(re.findall(r"`([A-Z][A-Z0-9_]+)`", section))
    names -= {"GPS_TYPE"}                                # the pre-4.5 name, said as such
    table = {s.name for s in ARDUPILOT_PARAMS}
    expanded = set()
    for n in names:
        expanded |= {f"{n}_{a}" for a in "XYZ"} if n == "VISO_POS_X/Y/Z" else {n}
    assert {n for n in expanded if n not in table} <= {"VISO_POS_X/Y/Z"}
    # ... and every value the table gives is the simulator's boot value
    for row in section.splitlines():
        cells = [c.strip() for c in row.strip("|").split("|")]
        if len(cells) < 2 or not re.match(r"^\d+", cells[1]):
            continue
        value = int(re.match(r"^\d+", cells[1]).group())
        for name in re.findall(r"`([A-Z][A-Z0-9_]+)`", cells[0].split("(")[0]):
            assert LAB_PARAMS[name] == value, name


def test_stream_params_exist_for_each_port_and_a_set_rate_streams_from_boot() -> None:
    names = {s.name for s in ARDUPILOT_PARAMS}
    assert {f"SR{n}_{g}" for n in range(4) for g in ("EXT_STAT", "POSITION", "EXTRA3")} <= names
    assert _arducopter().rate_hz(MSG_SYS_STATUS) == 0.0      # every SRn_* rate is 0
    # a lab that set SR0_EXT_STAT 2 (docs/lab.md, stream rates) gets SYS_STATUS from boot
    ap = _arducopter(boot_params={"SR0_EXT_STAT": 2})
    assert ap.rate_hz(MSG_SYS_STATUS) == 2.0 and _read(ap, "SR0_EXT_STAT") == 2

"""``mocapnav campaign --link mavlink``: the runs fly the simulated PX4 (or the ArduCopter
``link.mavlink.flavour`` names) over the MAVLink codecs instead of the AR.Drone."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapnav.campaign.campaign import Campaign, plan
from mocapnav.campaign.runner import run_one
from mocapnav.errors import ConfigError

HERE = Path(__file__).resolve().parent


def test_a_mavlink_campaign_flies_the_simulated_px4_and_says_so(tmp_path: Path,
                                                                 monkeypatch) -> None:
    from mocapnav.sim.autopilot import autopilot as autopilot_module

    p = plan(Campaign(tmp_path / "out", mission=HERE / "hold.yaml", seeds=(3,), link="mavlink"))
    (spec,) = p.specs
    assert spec.link == "mavlink" and p.definition["link"] == "mavlink"
    assert "--link mavlink" in spec.meta["command"]
    flown: list = []
    real_init = autopilot_module.SimAutopilot.__init__

    def init(self, *a, **k) -> None:
        real_init(self, *a, **k)
        flown.append(self.flavour)

    monkeypatch.setattr(autopilot_module.SimAutopilot, "__init__", init)
    row = run_one(spec).row
    assert flown == ["px4"] and row["passed"], row


def test_an_unknown_link_is_refused_before_anything_flies(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--link: expected one of ardrone, mavlink"):
        plan(Campaign(tmp_path / "out", mission=HERE / "hold.yaml", link="vrpn"))

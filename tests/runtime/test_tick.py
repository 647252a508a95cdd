"""The AR.Drone's command is computed at the link's send cycle (issue 19 item 3): a link that
sends on a cycle of its own calls the flight's control step right before each cycle, so the
supervisor steps once per PCMD sent, on the newest estimate, at the cycle's time; before the
link streams, while it is lost, and on MAVLink every estimate is stepped as it comes
(tests/runtime/test_handoff.py); a pilot's land or emergency still goes out at once."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path

import pytest

from helpers import write_file

from mocapnav.aio.mailbox import Mailbox
from mocapnav.config import Config
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.supervisor import ExitReason
from mocapnav.core.types import ZERO_COMMAND, LinkAction
from mocapnav.mission import load_mission
from mocapnav.operator.input import OperatorInput
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.runtime.cycle_steps import CycleSteps
from mocapnav.runtime.faults import Fault, Injector
from mocapnav.runtime.flight import Flight
from mocapnav.sim.direct import ARDRONE_RESEND_S

HOP = "name: hop\nwaypoints:\n  - {x_m: 0.6, y_m: 0.3, z_m: 1, hold_s: 2}\n"
CYCLE_S = 1.0 / 30.0


class _Ticks(CycleSteps):
    """The flight's CycleSteps, counting the link's hook calls under way."""

    __slots__ = ("rec",)

    def tick(self) -> None:
        self.rec.in_tick += 1
        try:
            super().tick()
        finally:
            self.rec.in_tick -= 1


class _Recorder:
    """Every control step (by whom: "tick" when the link's cycle hook made it, else the
    running task's name or "?" outside a task; clock time, estimate version and time, command
    version after it, the lead's send time) and every REF/PCMD cycle the AR.Drone session
    sends from its timer (clock time, command version carried)."""

    def __init__(self) -> None:
        self.steps: list[dict] = []
        self.cycles: list[tuple[float, int]] = []
        self.flight: Flight | None = None
        self.in_tick = 0

    def on_built(self, flight: Flight, setup: object, net: object) -> None:
        self.flight = flight
        step = flight._control_step
        old = flight._cycles
        ticks = _Ticks(old.link, old._step, old._done)
        ticks.rec = self
        flight._cycles = ticks

        def recorded(arg: None) -> None:
            task = asyncio.current_task()
            est = flight.estimates.value
            by = "tick" if self.in_tick else (task.get_name() if task else "?")
            row = {"task": by, "t": flight.clock.now_s(),
                   "est_v": flight.estimates.version, "est_t": est.t_s if est else None}
            try:
                step(arg)
            finally:
                row["cmd_v"] = flight.commands.version
                row["send_s"] = flight.lead._send_s
                self.steps.append(row)
        flight._control_step = recorded             # type: ignore[method-assign]
        session = getattr(flight.link, "session", None)
        if session is None:
            return
        handle = session.handle_timer

        def timer(now_s: float) -> list:
            before = session.stats.cycles
            events = handle(now_s)
            if session.stats.cycles > before:
                self.cycles.append((now_s, flight.commands.version))
            return events
        session.handle_timer = timer                 # type: ignore[method-assign]


def _hop(tmp_path: Path):
    return load_mission(write_file(tmp_path, "hop.yaml", HOP))


def test_over_the_wire_the_supervisor_steps_once_per_pcmd_sent(tmp_path: Path) -> None:
    rec = _Recorder()
    r = fly_simulated(Config(), _hop(tmp_path), fast=True, seed=3, on_built=rec.on_built)
    assert r.flight.reason is ExitReason.COMPLETED
    end = r.flight.supervisor.t_end_s
    assert end is not None
    cycles = [c for c in rec.cycles if c[0] <= end]
    ticked = [s for s in rec.steps if s["task"] == "tick"]
    assert len(cycles) > 200
    # one step right before every timed cycle while flying, at its instant, and no other
    assert len(ticked) == len(cycles)
    for s, (t, cmd_v) in zip(ticked, cycles):
        assert s["t"] == t
        assert s["cmd_v"] == cmd_v          # the cycle carries the command computed for it
    start = cycles[0][0]
    by_estimate = [s for s in rec.steps if start <= s["t"] <= end and s["task"] != "tick"]
    assert by_estimate == []               # streaming: estimates trigger no step
    before = [s for s in rec.steps if s["t"] < start]
    assert before and all(s["task"] != "tick" for s in before)   # per estimate, or idle
    # the newest estimate: at most one 120 Hz frame and the mocap's latency old
    ages = [s["t"] - s["est_t"] for s in ticked if s["est_t"] is not None]
    assert 0.0 <= min(ages) and max(ages) < 1.0 / 120.0 + 0.01
    # the steps: about a quarter of the estimates while streaming
    assert len(ticked) < 0.3 * r.flight.estimates.version
    gaps = [b[0] - a[0] for a, b in zip(cycles, cycles[1:])]
    assert max(gaps) == pytest.approx(CYCLE_S, abs=1e-6)


def test_a_command_computed_at_the_tick_carries_the_ticks_time(tmp_path: Path) -> None:
    """With the latency compensation, the command's send time (what the lead predicts to,
    plus the delay) is the cycle's own instant, and so is the time the log records."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, latency=dataclasses.replace(cfg.latency, enabled=True))
    rec = _Recorder()
    log = tmp_path / "hop.mcap"
    r = fly_simulated(cfg, _hop(tmp_path), fast=True, seed=4, on_built=rec.on_built,
                      log_path=log)
    assert r.flight.reason is ExitReason.COMPLETED
    ticked = [s for s in rec.steps if s["task"] == "tick"]
    assert len(ticked) > 200    # (a timer may fire an ulp before its deadline: 1e-9 s)
    assert all(abs(s["send_s"] - s["t"]) < 1e-9 for s in ticked)
    assert r.flight.lead.compensator is not None and r.flight.lead.compensator.predictions > 50

    from mocapnav.flightlog.reader import read_log

    logged = [rec_.t_s for rec_ in read_log(log) if rec_.channel == "/command"]
    tick_times = {round(s["t"], 6) for s in ticked}
    start, end = ticked[0]["t"], ticked[-1]["t"]
    streamed = [t for t in logged if start - 1e-6 <= t <= end + 1e-6]   # (ns in the log)
    assert len(streamed) == len(ticked)
    assert {round(t, 6) for t in streamed} == tick_times


def test_the_direct_simulator_link_also_asks_at_each_of_its_cycles(tmp_path: Path) -> None:
    rec = _Recorder()
    r = fly_simulated(Config(), _hop(tmp_path), fast=True, seed=5, direct=True,
                      on_built=rec.on_built)
    assert r.flight.reason is ExitReason.COMPLETED
    sends = r.flight.link.stats.sent
    ticked = [s for s in rec.steps if s["task"] == "tick"]
    assert ticked and [s for s in rec.steps if s["task"] not in ("tick", "control")] == []
    # every send but the REF level changes (take-off, land) computed at its cycle
    assert sends - 6 <= len(ticked) <= sends
    gaps = sorted(b["t"] - a["t"] for a, b in zip(ticked, ticked[1:]))
    assert gaps[len(gaps) // 2] == pytest.approx(ARDRONE_RESEND_S, abs=1e-9)


def test_while_the_link_is_lost_every_estimate_is_stepped_again(tmp_path: Path) -> None:
    """A 1.5 s outage of the vehicle's link mid-flight: once the session times out, the
    estimates step the supervisor as they come (its link-loss hover); streaming again, the
    cycles do."""
    rec = _Recorder()
    mission = load_mission(write_file(
        tmp_path, "hold.yaml", "name: hold\nwaypoints:\n  - {x_m: 0.3, y_m: 0, z_m: 1, "
                               "hold_s: 8}\n"))
    inj = Injector((Fault("outage", 8.0, 1.5),), Config())

    def on_built(flight: Flight, setup: object, net: object) -> None:
        inj.attach(flight, setup, net)  # type: ignore[arg-type]
        rec.on_built(flight, setup, net)
    r = fly_simulated(Config(), mission, fast=True, seed=6, on_built=on_built)
    assert r.flight.reason is ExitReason.COMPLETED
    t0 = inj.injected[0]
    assert t0 is not None
    during = [s for s in rec.steps if t0 + 0.6 < s["t"] < t0 + 1.4]
    assert len(during) > 60 and all(s["task"] != "tick" for s in during)
    after = [s for s in rec.steps if t0 + 3.0 < s["t"] < t0 + 4.0]
    assert after and {s["task"] for s in after} == {"tick"}


class _Pilot:
    """A pilot's device that makes ``request`` at ``t_s`` (flight clock)."""

    takes_off_on_request = False

    def __init__(self, flight: Flight, request: OperatorRequest, t_s: float) -> None:
        self.flight, self.request, self.t_s = flight, request, t_s
        self.sent_s: float | None = None

    def dashboard_keys(self) -> tuple[str, ...]:
        return ()

    async def run(self, out: Mailbox[OperatorInput]) -> None:
        clock = self.flight.clock
        out.put(OperatorInput((), ZERO_COMMAND, "pilot", True, clock.now_s()))
        await clock.sleep_until(self.t_s)
        self.sent_s = clock.now_s()
        out.put(OperatorInput((self.request,), ZERO_COMMAND, "pilot", True, self.sent_s, 1))
        await asyncio.Event().wait()


@pytest.mark.parametrize("request_, level", [
    (OperatorRequest.LAND, (False, False)), (OperatorRequest.EMERGENCY, (False, True)),
    (None, (False, False))])   # None: SIGINT (Flight.interrupt)
def test_a_pilots_land_or_emergency_leaves_within_a_cycle(tmp_path: Path, request_, level
                                                          ) -> None:
    refs: list[tuple[float, bool, bool]] = []
    pilot: list[_Pilot] = []
    t_req = 7.013   # between two cycles

    def on_built(flight: Flight, setup, net) -> None:
        if request_ is not None:
            pilot.append(_Pilot(flight, request_, t_req))
            flight.operators.append(pilot[0])   # type: ignore[arg-type]
        else:
            flight.clock.call_at(t_req, flight.interrupt)
        receive_ref = setup.peer.receive_ref

        def seen(fly: bool, emergency: bool = False) -> None:
            refs.append((flight.clock.now_s(), fly, emergency))
            receive_ref(fly, emergency)
        setup.peer.receive_ref = seen
    mission = load_mission(write_file(
        tmp_path, "hold.yaml", "name: hold\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, "
                               "hold_s: 20}\n"))
    r = fly_simulated(Config(), mission, fast=True, seed=7, on_built=on_built)
    assert r.flight.reason in (ExitReason.OPERATOR_LAND, ExitReason.OPERATOR_STOP,
                               ExitReason.INTERRUPTED)
    if pilot:
        assert pilot[0].sent_s == pytest.approx(t_req, abs=1e-9)
    first = next(t for t, fly, em in refs if t >= t_req and (fly, em) == level)
    # the vehicle has it within one cycle (it goes out at once: the wire's latency only)
    assert first - t_req < CYCLE_S
    assert any(t < t_req and fly for t, fly, _ in refs)   # it was flying before
    assert r.flight.commands.value is not None
    if request_ is OperatorRequest.EMERGENCY:
        assert r.flight.commands.value.action is LinkAction.EMERGENCY

"""The simulated autopilot's MAVLink side, sans-I/O: fed datagrams with their sender and the
time, it returns the datagrams to send and their destinations; :meth:`SimAutopilot.handle_timer`
at :meth:`SimAutopilot.next_deadline_s` sends the streams and forgets silent clients.

It plays the autopilot's MAVLink module and estimator around a
:class:`~mocapnav.sim.model.px4.Px4Vehicle` (``flavour="px4"``) or an
:class:`~mocapnav.sim.model.ardupilot.ArduCopterVehicle` (``flavour="ardupilot"``) flown by a
:class:`~mocapnav.sim.model.simulator.Simulator`, with the codec the link uses (protocols.md
section 4; every byte through pymavlink). Times: ``now_s`` is the caller's clock, ``t0_s`` the
clock time of simulator time 0; before handing the vehicle anything the simulator is advanced
to ``now_s - t0_s``.

- Who hears it: the configured ``destinations`` from the start, unprompted, and every client
  that has sent a datagram (up to ``MAX_CLIENTS``; one silent for ``CLIENT_TIMEOUT_S`` is
  forgotten). Streams and STATUSTEXT go to all of them; the answer to a request
  (COMMAND_ACK, PARAM_VALUE of a read or list, TIMESYNC, PING, a requested message) to the
  requester.
- Streams and requestable messages: :mod:`~mocapnav.sim.autopilot.telemetry`; commands:
  :mod:`~mocapnav.sim.autopilot.commands`; parameters: :mod:`~mocapnav.sim.autopilot.params`;
  setpoints: :mod:`~mocapnav.sim.autopilot.targets`.
- External position: VISION_POSITION_ESTIMATE and ODOMETRY (frame LOCAL_NED or LOCAL_FRD;
  PX4 fuses estimator types VISION, VIO and UNKNOWN) give the vehicle its position (older
  than ``mocap_timeout_s`` the position is invalid, and in the air the failsafe descends
  (PX4) or switches to LAND (ArduCopter)). ATT_POS_MOCAP and ODOMETRY of estimator type MOCAP
  are counted but not fused by PX4 (its receiver routes them to ``vehicle_mocap_odometry``,
  which EKF2 up to v1.15 does not read) unless ``fuse_att_pos_mocap``; ArduPilot fuses all
  three (VISO_TYPE 1).
- SET_GPS_GLOBAL_ORIGIN sets the origin and is answered with GPS_GLOBAL_ORIGIN; TIMESYNC
  requests (tc1 0) are answered with the simulator time in ns; PX4 sends its own at 10 Hz to
  its clients and learns their clock from the answers; a vision sample is fused at the time
  the firmware gives its stamp (:mod:`~mocapnav.sim.autopilot.timesync`,
  :mod:`~mocapnav.sim.autopilot.vision_fusion`: PX4's sync_stamp, ArduPilot's jitter
  correction, less EKF2_EV_DELAY / VISO_DELAY_MS); PING requests are echoed.
- STATUSTEXT carries what the commander prints (arming and its denials, failsafes, modes).
- Malformed datagrams are counted and dropped; nothing raises out of :meth:`feed`.

Not modelled: missions, COMMAND_INT, signing, PARAM_EXT, RC.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import (
    CommandLong,
    DatagramParser,
    Heartbeat,
    MavlinkCodecError,
    MavResult,
    MocapPose,
    Odometry,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    Ping,
    SetGpsGlobalOrigin,
    TimeSync,
    RequestEvent,
    VehicleEndpoint,
    VelocitySetpoint,
)
from mocapnav.sim.autopilot.commands import CommandHandler
from mocapnav.sim.autopilot.events import EventSender
from mocapnav.sim.autopilot.arducopter_params import ARDUPILOT_PARAMS, LAB_PARAMS
from mocapnav.sim.autopilot.params import PX4_PARAMS, ParamTable
from mocapnav.sim.autopilot.streams import StreamSchedule
from mocapnav.sim.autopilot.targets import fly_setpoint, read_setpoint
from mocapnav.sim.autopilot.timesync import PX4_TIMESYNC_PERIOD_S
from mocapnav.sim.autopilot.vision_intake import VisionIntake
from mocapnav.sim.autopilot.telemetry import (
    ARDUPILOT_DEFAULT_RATES_HZ,
    ARDUPILOT_REQUESTABLE,
    DATA_STREAMS,
    MSG_GPS_GLOBAL_ORIGIN,
    MSG_HEARTBEAT,
    PX4_REQUESTABLE,
    PX4_SITL_ORIGIN,
    Telemetry,
)
from mocapnav.sim.model import ardupilot as apm
from mocapnav.sim.model import px4 as px4m
from mocapnav.sim.model.simulator import Simulator

Addr = tuple[str, int]
Datagram = tuple[bytes, Addr]
"""A datagram to send and its destination."""

CLIENT_TIMEOUT_S = 5.0
"""A client silent this long is forgotten (MAVLink's heartbeat timeout is a few seconds)."""

MAX_CLIENTS = 8
"""Clients served at once; a new one beyond this replaces the longest-silent."""

_SR_GROUPS = {"EXT_STAT": mavcommon.MAV_DATA_STREAM_EXTENDED_STATUS,
              "POSITION": mavcommon.MAV_DATA_STREAM_POSITION,
              "EXTRA1": mavcommon.MAV_DATA_STREAM_EXTRA1,
              "EXTRA3": mavcommon.MAV_DATA_STREAM_EXTRA3}
"""The SRn_* groups whose messages the simulator encodes (telemetry.DATA_STREAMS)."""

@dataclass
class EndpointStats:
    datagrams: int = 0
    malformed: int = 0           # datagrams with a bad, unknown or truncated frame
    not_for_us: int = 0          # commands/setpoints addressed to another system/component
    setpoints: int = 0           # setpoints handed to the vehicle
    setpoints_ignored: int = 0   # masks, frames or modes the autopilot would not fly
    mocap_poses: int = 0         # every external pose (ATT_POS_MOCAP, VISION_..., ODOMETRY)
    att_pos_mocap: int = 0
    vision_poses: int = 0        # VISION_POSITION_ESTIMATE
    odometry: int = 0
    fused: int = 0               # external poses the estimator took
    commands: int = 0
    companion_heartbeats: int = 0
    params_set: int = 0
    timesyncs: int = 0
    ignored: int = 0             # other valid messages
    sent: int = 0
    statustexts: list[str] = field(default_factory=list)
    refusals: list[tuple[float, int, str, str]] = field(default_factory=list)
    """(time s, MAV_CMD, MAV_RESULT name, reason) of every command not accepted."""


class SimAutopilot:
    """The MAVLink side of ``sim``'s vehicle (see the module docstring for the keywords)."""

    def __init__(self, sim: Simulator, *, t0_s: float = 0.0, flavour: str = "px4",
                 system_id: int = 1, component_id: int = 1,
                 destinations: Iterable[Addr] = (), fuse_att_pos_mocap: bool = False,
                 position_loss_failsafe: bool = True,
                 origin: tuple[float, float, float] | None = PX4_SITL_ORIGIN,
                 settle_s: float | None = None,
                 boot_params: dict[str, float] | None = None,
                 signing_key: bytes | None = None, signing_unix_s: float = 0.0) -> None:
        if flavour not in ("px4", "ardupilot"):
            raise ValueError(f"flavour: expected 'px4' or 'ardupilot', got {flavour!r}")
        vehicle = sim.vehicle
        self.apm = flavour == "ardupilot"
        if self.apm and not isinstance(vehicle, apm.ArduCopterVehicle):
            raise ValueError("flavour 'ardupilot' needs an ArduCopterVehicle")
        self.flavour = flavour
        self.sim = sim
        self.vehicle = vehicle
        self.t0_s = t0_s
        self.destinations = tuple((str(h), int(p)) for h, p in destinations)
        self.stats = EndpointStats()
        autopilot = (mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA if self.apm
                     else mavcommon.MAV_AUTOPILOT_PX4)
        # signing: PX4 (a key on its SD card, "MAVLink Message Signing") and ArduPilot
        # (GCS_Signing.cpp) sign every frame once given a key and refuse unsigned ones (the
        # firmware let a few through, e.g. RADIO_STATUS; this one none)
        self._tx = VehicleEndpoint(system_id, component_id, autopilot=autopilot,
                                   signing_key=signing_key, signing_unix_s=signing_unix_s)
        self._parser = DatagramParser(signing_key)
        self.telemetry = Telemetry(self._tx, vehicle, ardupilot=self.apm, origin=origin)
        self.streams = StreamSchedule(ARDUPILOT_DEFAULT_RATES_HZ if self.apm else None,
                                      ARDUPILOT_REQUESTABLE if self.apm else PX4_REQUESTABLE)
        self.params = ParamTable(ARDUPILOT_PARAMS if self.apm else PX4_PARAMS, vehicle,
                                 bytewise=not self.apm,
                                 boot_values={**LAB_PARAMS, **(boot_params or {})}
                                 if self.apm else boot_params)
        self._commands = CommandHandler(vehicle, self.telemetry, self.streams,
                                        ardupilot=self.apm)
        self.events = None if self.apm else EventSender(self._tx)
        """PX4's events protocol (ArduPilot has none: it explains itself in STATUSTEXT)."""
        self.remote: Addr | None = None
        """The sender of the last datagram (None before the first)."""
        self.vision = VisionIntake(self.params, ardupilot=self.apm,
                                   fuse_att_pos_mocap=fuse_att_pos_mocap,
                                   in_air=lambda: vehicle.airborne)
        """Which external poses are fused, and when (sim.autopilot.vision_intake)."""
        self.timesync, self.jitter, self.fusion = (self.vision.timesync, self.vision.jitter,
                                                   self.vision.fusion)
        self.telemetry.fusion = self.fusion     # LOCAL_POSITION_NED: the estimate, not the truth
        self._timesync_next_s = t0_s
        self._clients: dict[Addr, float] = {}
        self._now_s = t0_s
        self._out: list[Datagram] = []
        vehicle.set_params(position_loss_failsafe=position_loss_failsafe)
        self._make_strict(settle_s)
        self._boot_stream_rates()

    def _boot_stream_rates(self) -> None:
        """ArduCopter streams at boot what the port's SRn_* parameters say (SR0: the port
        played here; all 0 unless a lab set them): GCS_MAVLINK::initialise_message_intervals
        _from_streamrates, one rate per REQUEST_DATA_STREAM group."""
        if not self.apm:
            return
        for group, stream_id in _SR_GROUPS.items():
            rate = self.params.stored(f"SR0_{group}", 0.0)
            for msg_id in DATA_STREAMS.get(stream_id, ()) if rate > 0 else ():
                self.streams.set_rate(msg_id, rate, self._now_s)

    def _make_strict(self, settle_s: float | None) -> None:
        """The firmware's boot and readiness rules, which the bare vehicle model leaves out:
        ArduCopter boots (MAV_STATE_BOOT), settles ``settle_s`` (default apm.SETTLE_S) and
        checks VisOdom and AHRS home (VISO_TYPE 1); PX4's heading settles ``settle_s``
        (default px4.HEADING_SETTLE_S) after vision starts, and Hold needs the origin."""
        c = self.vehicle.commander
        if isinstance(c, apm.ArduCopterCommander):
            c.boot_s = min(apm.BOOT_S, apm.SETTLE_S if settle_s is None else settle_s)
            c.settle_s = apm.SETTLE_S if settle_s is None else settle_s
            c.external_nav = self.vision.enabled()
        elif isinstance(c, px4m.Px4Commander):
            c.heading_settle_s = px4m.HEADING_SETTLE_S if settle_s is None else settle_s
            c.global_origin = self.telemetry.origin is not None
            # seeded from the simulator's generator without drawing from it (spawn)
            c.climb_drift = px4m.ClimbDrift.seeded(self.sim.rng.spawn(1)[0])

    @property
    def clients(self) -> list[Addr]:
        """The clients currently served (besides :attr:`destinations`)."""
        return list(self._clients)

    @property
    def fuse_att_pos_mocap(self) -> bool:
        return self.vision.fuse_att_pos_mocap

    @property
    def origin(self) -> tuple[float, float, float] | None:
        return self.telemetry.origin

    def rate_hz(self, msg_id: int) -> float:
        """The current stream rate of ``msg_id`` (0: not streamed)."""
        return self.streams.rate_hz(msg_id)

    # -- the caller's side ------------------------------------------------------------------
    def feed(self, data: bytes, sender: Addr, now_s: float) -> list[Datagram]:
        """One datagram from ``sender`` at clock time ``now_s``: what to send in answer."""
        self._now_s = now_s
        self._out = []
        self._heard(sender)
        self.stats.datagrams += 1
        events, junk = self._parser.feed(data)
        if junk:
            self.stats.malformed += 1
        for event in events:
            self._handle(event, sender)
        self._flush_notices()
        return self._take_out()

    def handle_timer(self, now_s: float) -> list[Datagram]:
        """The streams due at clock time ``now_s``, and what the commander printed; clients
        silent for ``CLIENT_TIMEOUT_S`` are forgotten."""
        self._now_s = now_s
        self._out = []
        self.expire_clients(now_s)
        t = self._sim_now()
        for msg_id in self.streams.due(now_s):
            self._send_message(msg_id, t)
        if not self.apm and now_s >= self._timesync_next_s - 1e-6:   # a rounding early too
            # PX4 on an onboard link: TIMESYNC requests at 10 Hz (mavlink_main.cpp)
            self._timesync_next_s = now_s + PX4_TIMESYNC_PERIOD_S
            if self._clients:
                self._send(self._tx.encode_timesync(0, round(t * 1e9)), list(self._clients))
        current = self.events.current_due(now_s) if self.events is not None else None
        if current is not None:
            self._send(current)
        self.vehicle.commander.prearm_report(t, self.vehicle)  # type: ignore[attr-defined]
        self._flush_notices()
        return self._take_out()

    def next_deadline_s(self) -> float:
        """When :meth:`handle_timer` wants to run next (clock seconds; -inf: now)."""
        due = self.streams.next_deadline_s()
        return due if self.apm else min(due, self._timesync_next_s)

    def expire_clients(self, now_s: float) -> None:
        for a in [a for a, t in self._clients.items() if now_s - t > CLIENT_TIMEOUT_S]:
            del self._clients[a]

    # -- receiving ------------------------------------------------------------------------
    def _sim_now(self) -> float:
        """Advance the simulation to the clock's now; its time (s)."""
        t = self._now_s - self.t0_s
        if t > self.sim.t_s:
            self.sim.advance_to(t)
        v = self.vehicle
        self.fusion.record(self.sim.t_s, (v.x_w_m, v.y_w_m, v.z_w_m))
        return self.sim.t_s

    def _heard(self, sender: Addr) -> None:
        self.remote = sender
        if sender not in self._clients and len(self._clients) >= MAX_CLIENTS:
            del self._clients[min(self._clients, key=self._clients.__getitem__)]
        new = sender not in self._clients
        self._clients[sender] = self._now_s
        if new and sender not in self.destinations:
            self._send_message(MSG_HEARTBEAT, self.sim.t_s, [sender])   # need not wait 1 s

    def _for_us(self, target_system: int, target_component: int) -> bool:
        ok = (target_system in (0, self._tx.system_id)
              and target_component in (0, self._tx.component_id))
        if not ok:
            self.stats.not_for_us += 1
        return ok

    def _handle(self, event: object, sender: Addr) -> None:
        match event:
            case VelocitySetpoint():
                if self._for_us(event.target_system, event.target_component):
                    self._on_setpoint(event)
            case CommandLong():
                if self._for_us(event.target_system, event.target_component):
                    self._on_command(event, sender)
            case MocapPose() | Odometry():
                self._fuse(self.vision.takes(event, self.stats, self._sim_now))
            case ParamRequestList():
                if self._for_us(event.target_system, event.target_component):
                    for i, name in enumerate(self.params.names):
                        self._send_param(name, i, [sender])
            case ParamRequestRead():
                if self._for_us(event.target_system, event.target_component):
                    names = self.params.names
                    name = (names[event.param_index]
                            if 0 <= event.param_index < len(names) else event.param_id)
                    if name in self.params:
                        self._send_param(name, self.params.index(name), [sender])
            case ParamSet():
                if self._for_us(event.target_system, event.target_component):
                    self._on_param_set(event)
            case TimeSync():
                if event.tc1_ns == 0:
                    self.stats.timesyncs += 1
                    now_ns = max(1, round(self._sim_now() * 1e9))   # tc1 0 is a request
                    self._send(self._tx.encode_timesync(now_ns, event.ts1_ns), [sender])
                elif not self.apm:       # an answer to ours: mavlink_timesync.cpp tc1 > 0
                    self.timesync.update(self._sim_now(), event.tc1_ns, event.ts1_ns)
            case Ping():
                if event.target_system == 0 and event.target_component == 0:
                    self._send(self._tx.encode_ping(event.time_usec, event.seq, event.sys_id,
                                                    event.comp_id), [sender])
            case RequestEvent():
                if self.events is not None and self._for_us(event.target_system,
                                                            event.target_component):
                    for frame in self.events.resend(event.first_sequence, event.last_sequence,
                                                    event.sys_id, event.comp_id):
                        self._send(frame, [sender])
            case SetGpsGlobalOrigin():
                if event.target_system == self._tx.system_id:
                    self.telemetry.set_origin(self._sim_now(), event.lat_deg, event.lon_deg,
                                              event.alt_m)
                self._send_message(MSG_GPS_GLOBAL_ORIGIN, self.sim.t_s, [sender])
            case Heartbeat():
                self.stats.companion_heartbeats += 1
            case _ if getattr(event, "get_type", lambda: "")() == "REQUEST_DATA_STREAM":
                self._on_request_data_stream(event)
            case _:
                self.stats.ignored += 1

    def _on_request_data_stream(self, m: object) -> None:
        """REQUEST_DATA_STREAM (ArduPilot only; PX4's receiver ignores it): each message of
        the group at ``req_message_rate`` Hz, or off (GCS_Common.cpp
        GCS_MAVLINK::handle_request_data_stream)."""
        if not self.apm or not self._for_us(m.target_system, m.target_component):  # type: ignore
            self.stats.ignored += 1
            return
        sid, rate = int(m.req_stream_id), float(m.req_message_rate)  # type: ignore[attr-defined]
        on = bool(m.start_stop)  # type: ignore[attr-defined]
        groups = DATA_STREAMS.values() if sid == mavcommon.MAV_DATA_STREAM_ALL else (
            [DATA_STREAMS[sid]] if sid in DATA_STREAMS else [])
        for msg_id in (i for g in groups for i in g):
            self.streams.set_rate(msg_id, rate if on else 0.0, self._now_s)

    def _fuse(self, fused: bool) -> None:
        if not fused:
            return
        t = self._sim_now()
        self.stats.fused += 1
        self.vehicle.receive_vision(t)
        if self.telemetry.home is None and self.telemetry.origin is not None:
            self.telemetry.set_home()

    def _on_setpoint(self, sp: VelocitySetpoint) -> None:
        how = read_setpoint(sp, ardupilot=self.apm)
        if how is None:
            self.stats.setpoints_ignored += 1
            return
        t = self._sim_now()
        self.stats.setpoints += 1
        fly_setpoint(self.vehicle, sp, how, t, ardupilot=self.apm)

    def _on_param_set(self, ev: ParamSet) -> None:
        if ev.param_id not in self.params:
            return                                   # PX4 and ArduPilot stay silent
        if self.params.set_from_wire(ev.param_id, ev.value):
            self.stats.params_set += 1
        self._send_param(ev.param_id, self.params.index(ev.param_id), None)   # to everyone

    def _on_command(self, cmd: CommandLong, sender: Addr) -> None:
        self.stats.commands += 1
        t = self._sim_now()
        result, reason, then_send = self._commands.execute(t, cmd, self._now_s)
        if result is not MavResult.ACCEPTED:
            self.stats.refusals.append((t, cmd.command, result.name, reason))
        self._send(self._tx.encode_command_ack(cmd.command, result, target_system=cmd.sys_id,
                                               target_component=cmd.comp_id), [sender])
        if then_send is not None:
            self._send_message(then_send, self.sim.t_s, [sender])

    # -- sending --------------------------------------------------------------------------
    def _audience(self) -> list[Addr]:
        self.expire_clients(self._now_s)
        return list(dict.fromkeys([*self.destinations, *self._clients]))

    def _send(self, data: bytes, to: list[Addr] | None = None) -> None:
        """To ``to``, or (None) to every destination and client."""
        for addr in self._audience() if to is None else to:
            self._out.append((data, addr))
            self.stats.sent += 1

    def _take_out(self) -> list[Datagram]:
        out, self._out = self._out, []
        return out

    def _send_param(self, name: str, index: int, to: list[Addr] | None) -> None:
        spec = self.params.spec(name)
        self._send(self._tx.encode_param_value(name, self.params.wire_value(name),
                                               spec.param_type, len(self.params), index,
                                               bytewise=not self.apm), to)

    def _send_message(self, msg_id: int, t_s: float, to: list[Addr] | None = None) -> None:
        if not self.telemetry.available(msg_id, t_s):
            return
        try:
            self._send(self.telemetry.encode(msg_id, t_s), to)
        except MavlinkCodecError:
            # a state the wire cannot carry (e.g. a diverged simulation): skip this one
            self.stats.ignored += 1

    def _flush_notices(self) -> None:
        notes = self.vehicle.notices
        while notes:
            _, severity, text = notes.pop(0)
            self.stats.statustexts.append(text)
            del self.stats.statustexts[:-200]
            self._send(self._tx.encode_statustext(int(severity), text))
        events = getattr(self.vehicle.commander, "events", None)
        while events and self.events is not None:
            t_s, name, levels, args = events.pop(0)
            self._send(self.events.publish(t_s, name, levels, args))

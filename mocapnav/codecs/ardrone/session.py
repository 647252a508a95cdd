"""The AR.Drone 2.0 client session, sans-I/O: navdata and time in, events and datagrams out.

:class:`ArdroneSession` is the protocol half of the daemon's AR.Drone link (the asyncio half,
:mod:`mocapnav.adapters.ardrone`, owns the two UDP sockets and the clock). As aioquic does,
every call that depends on time takes ``now_s`` (seconds on the caller's clock), and the
session says when it next wants :meth:`~ArdroneSession.handle_timer`::

    events = session.start(now_s)                  # the first wake-up
    loop:
        send every (port, datagram) of session.datagrams_to_send()
        wait for navdata, a new command, or until session.next_deadline_s()
        events = session.feed(navdata_datagram, now_s)   # from the drone's navdata port
        events = session.request(command, now_s)         # the daemon's newest command
        events = session.handle_timer(now_s)

AT commands go to the drone's port 5556 (:attr:`Port.AT`), the wake-up to its navdata port
5554 (:attr:`Port.NAVDATA`) from the socket the caller reads navdata on (the drone answers
there).

Start-up (the states and every transition: :mod:`.startup`)::

    WAKING                01 00 00 00 -> drone:5554, resent until navdata arrives
    CONFIGURING           bootstrap navdata: AT*CONFIG "general:navdata_demo","TRUE" (resent;
                          "FALSE" for full navdata, with ``navdata_options``)
    ACKNOWLEDGING         command-ACK bit seen: AT*CTRL=seq,5,0, until demo packets arrive
    LIMITS                demo navdata: one setting sent, until the drone shows the ACK bit
    LIMITS_ACKNOWLEDGING  its ACK answered with AT*CTRL=seq,5,0, until the bit clears
    STREAMING             demo navdata -> status; AT*REF + AT*PCMD at ``command_rate_hz``
    FAILED                a setting was never acknowledged (:class:`SettingNotAcknowledged`)

The settings (when ``send_control_limits``) select mocapnav's multi-configuration ids and then
set the drone's limits to the velocity loop's (``TiltParams``; ``altitude_max_m`` too when
given), each as one datagram ``AT*CONFIG_IDS=seq,"session","profile","application"`` +
``AT*CONFIG=seq+1,"key","value"``, in this order::

    custom:session_id, custom:profile_id, custom:application_id     (the ids: CONFIG_IDS)
    general:navdata_options (the mask, only for full navdata: a per-application key)
    control:euler_angle_max (rad), control:control_vz_max (mm/s), control:control_yaw (rad/s)
    control:altitude_max (mm, only with altitude_max_m)

An unacknowledged setting (or its CTRL) is resent every ``STARTUP_RESEND_S``; after
``CONFIG_TRIES`` sends the session fails with a :class:`SessionFailed` event naming it. No REF
is sent before every setting is acknowledged, so the drone never takes off with limits other
than the ones the velocity loop computes its fractions of.

STREAMING: a REF and a PCMD from the newest command every ``1 / command_rate_hz`` (drift-free,
:func:`mocapnav.core.schedule.next_due_s`: a late cycle is not followed by a burst). A command
that changes the REF level (take off, land, emergency) goes out at once and the period restarts
from it; any other new command (a new velocity) waits for the next cycle. The emergency bit
toggles the drone's emergency state, so it is held only until navdata shows the emergency.

In every state a packet with the com-watchdog bit is answered with AT*COMWDG. No valid
navdata for ``NAVDATA_TIMEOUT_S``: the session reports the drone disconnected and starts over
from WAKING with the AT sequence back at 1 (which resets the drone's counter), setting the
limits again. While not STREAMING no REF/PCMD is sent: a drone without our commands hovers on
its own after 2 s, which is safer than steering it blind; but a LAND or EMERGENCY command goes
out as a REF with every navdata packet of the reconnect, before the settings are set again.
The REF fly bit (which takes a landed drone off) goes out for TAKEOFF, and for FLY and HOVER
only while navdata at most ``FLY_NAVDATA_MAX_AGE_S`` old says the drone is in the air; navdata
saying landed clears it, staler navdata sends PCMD without a REF. No navdata at all for
``no_navdata_warn_s`` (since the start, or since the last packet): one :class:`NoNavdata`
warning, until navdata arrives again.

Errors say whose fault they are: the drone's (``origin`` REMOTE: :class:`SettingNotAcknowledged`,
a :class:`LinkError`; undecodable navdata is only counted in ``stats.malformed``), or the
caller's (LOCAL: :class:`SessionUsageError`, e.g. feeding a FAILED session).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mocapnav.codecs.ardrone.at_encoder import AtEncoder, pack_own
from mocapnav.codecs.ardrone.common import (
    ALTITUDE_MAX_KEY,
    APPLICATION_ID_KEY,
    CONTROL_VZ_MAX_KEY,
    CONTROL_YAW_KEY,
    CTRL_MODE_ACK,
    EULER_ANGLE_MAX_KEY,
    NAVDATA_OPTIONS_KEY,
    NAVDATA_PORT,
    NAVDATA_WAKEUP,
    PROFILE_ID_KEY,
    SESSION_ID_KEY,
    ArdroneError,
    config_float,
    config_id,
)
from mocapnav.codecs.ardrone.navdata import (
    NAVDATA_DEMO_KEY,
    NavdataPacket,
    NavdataReceiver,
    mode_of_control_state,
)
from mocapnav.codecs.ardrone.session_events import (
    NoNavdata,
    Origin,
    Port,
    SessionEvent,
    SessionFailed,
    SessionStats,
    SessionUsageError,
    SettingNotAcknowledged,
    StateChanged,
    StatusChanged,
)
from mocapnav.codecs.ardrone.startup import (
    TRANSITIONS,
    Input,
    SessionState,
    Step,
    classify,
    resend_input,
)
from mocapnav.core.schedule import next_due_s
from mocapnav.core.tilt import ArdroneInputs, TiltParams, ardrone_inputs, ardrone_level
from mocapnav.core.types import DroneMode, LinkAction, LinkCommand

__all__ = [
    "COMMAND_RATE_HZ", "CONFIG_IDS", "CONFIG_TRIES", "NAVDATA_TIMEOUT_S", "NO_NAVDATA_WARN_S",
    "STARTUP_RESEND_S", "WAKEUP_RESEND_S", "ArdroneSession", "NoNavdata", "Origin", "Port",
    "SessionEvent", "SessionFailed", "SessionState", "SessionStats", "SessionUsageError",
    "SettingNotAcknowledged", "StateChanged", "StatusChanged", "control_limits",
    "mode_from_navdata",
]

COMMAND_RATE_HZ = 30.0
"""REF/PCMD cycles per second by default: the SDK sends every ~30 ms (the drone sets its com
watchdog after ~50 ms without a command, and hovers after 2 s). ``link.ardrone.command_rate_hz``."""

NO_NAVDATA_WARN_S = 2.0
"""Silence on the navdata port this long and the user is told (``link.ardrone``)."""

CONFIG_TRIES = 5
"""Sends of one setting (or of its AT*CTRL acknowledgement) before the session gives up on it:
with ``STARTUP_RESEND_S`` about a second, some 15 demo navdata packets."""

CONFIG_IDS = (config_id("mocapnav session"), config_id("mocapnav user"),
              config_id("mocapnav application"))
"""mocapnav's multi-configuration session, profile and application ids, made as the SDK makes
them (CRC-32 of a name, 8 hex digits): ``("c6f52afb", "43106e2c", "eb987cec")``. Fixed, so a
drone keeps one mocapnav session however often the daemon connects."""

NAVDATA_TIMEOUT_S = 0.5
"""About 7 demo packets missed at 15 Hz: the drone or the Wi-Fi is gone, so start over."""

WAKEUP_RESEND_S = 0.2
"""The wake-up is one small datagram that may be lost, or sent before the drone listens."""

STARTUP_RESEND_S = 0.2
"""A CONFIG or its CTRL acknowledgement may be lost: ask again after a few navdata periods."""

FLY_NAVDATA_MAX_AGE_S = 0.2
"""Three demo navdata periods at 15 Hz: the newest navdata must be this fresh for a FLY or HOVER
to carry the REF fly bit. A drone gone silent longer may have been replaced (a reboot, a fresh
drone on the same address) by one sitting landed, which the fly bit would take off."""

_STOPS = (LinkAction.LAND, LinkAction.EMERGENCY)
"""Commands sent as a REF with every navdata packet of a reconnect (a REF that does not fly is
safe at any time), before the settings are set again."""

_EPS_S = 1e-6
"""Timers may fire an ulp early on a virtual clock; a deadline this close counts as due."""


def mode_from_navdata(packet: NavdataPacket) -> DroneMode:
    """The vehicle mode a navdata packet reports: the emergency bit first, then the demo
    option's control state; UNKNOWN without a demo option or for states we do not fly in."""
    if packet.emergency:
        return DroneMode.EMERGENCY
    if packet.demo is None:
        return DroneMode.UNKNOWN
    return mode_of_control_state(packet.demo.ctrl_state)


def control_limits(tilt: TiltParams, altitude_max_m: float | None = None
                   ) -> list[tuple[str, str]]:
    """The drone's settings for the velocity loop's limits, in the drone's units, in the order
    they are sent: euler_angle_max (rad), control_vz_max (mm/s), control_yaw (rad/s), and
    altitude_max (mm, an integer) when ``altitude_max_m`` is given."""
    limits = [(EULER_ANGLE_MAX_KEY, config_float(tilt.tilt_max_rad)),
              (CONTROL_VZ_MAX_KEY, config_float(tilt.vz_max_mps * 1000.0)),
              (CONTROL_YAW_KEY, config_float(tilt.yaw_rate_max_radps))]
    if altitude_max_m is not None:
        limits.append((ALTITUDE_MAX_KEY, str(round(altitude_max_m * 1000.0))))
    return limits


def _status_of(packet: NavdataPacket, now_s: float) -> StatusChanged:
    demo = packet.demo
    v_b = None
    if demo is not None:   # navdata is front-right-down; the daemon's body is FLU
        vf, vr, vd = demo.v_b_frd_mps
        v_b = (vf, -vr, -vd)
    return StatusChanged(now_s, mode_from_navdata(packet),
                         float(demo.battery_pct) if demo else None, True, v_b,
                         now_s if v_b else None)


class ArdroneSession:
    """The client session with the AR.Drone at ``host`` (named in messages only; the caller
    filters datagrams by sender). ``tilt``: the drone's limits and the velocity loop's gains;
    ``send_control_limits``: set them on the drone before anything flies (``altitude_max_m``
    too; None: left as the drone has it); ``command_rate_hz``: the REF/PCMD rate;
    ``no_navdata_warn_s``: silence before :class:`NoNavdata`; ``stats``: the counters to count
    into (a caller may pass a subclass with counters of its own).

    Public state: :attr:`state`, :attr:`settings`, :attr:`stats`, :attr:`error`.
    """

    def __init__(self, host: str = "127.0.0.1", tilt: TiltParams | None = None, *,
                 navdata_port: int = NAVDATA_PORT, command_rate_hz: float = COMMAND_RATE_HZ,
                 send_control_limits: bool = True, no_navdata_warn_s: float = NO_NAVDATA_WARN_S,
                 altitude_max_m: float | None = None, stats: SessionStats | None = None,
                 navdata_options: int | None = None) -> None:
        if not command_rate_hz > 0.0:
            raise ValueError(f"command_rate_hz: expected > 0, got {command_rate_hz!r}")
        if not no_navdata_warn_s > 0.0:
            raise ValueError(f"no_navdata_warn_s: expected > 0, got {no_navdata_warn_s!r}")
        self.host, self.navdata_port = host, navdata_port
        self.tilt = tilt if tilt is not None else TiltParams()
        self.period_s = 1.0 / command_rate_hz
        self.no_navdata_warn_s = no_navdata_warn_s
        self.stats = stats if stats is not None else SessionStats()
        self.navdata_options = navdata_options
        """None: demo navdata; a ``general:navdata_options`` mask: full navdata with it."""
        self.settings: list[tuple[str, str]] = []
        """What LIMITS sends, in order: the ids, the navdata options (full navdata only), then
        the limits (empty: LIMITS is skipped)."""
        if send_control_limits or navdata_options is not None:
            session, profile, application = CONFIG_IDS
            self.settings = [(SESSION_ID_KEY, session), (PROFILE_ID_KEY, profile),
                             (APPLICATION_ID_KEY, application)]
        if navdata_options is not None:
            self.settings.append((NAVDATA_OPTIONS_KEY, str(navdata_options)))
        if send_control_limits:
            self.settings += control_limits(self.tilt, altitude_max_m)
        self.error: SettingNotAcknowledged | None = None
        self._state = SessionState.WAKING
        self._started = False
        self._encoder = AtEncoder()
        self._receiver = NavdataReceiver()
        self._command: LinkCommand | None = None
        self._packet: NavdataPacket | None = None   # newest of this connection only
        self._last_rx_s = 0.0
        self._next_retry_s = 0.0
        self._next_cycle_s = 0.0
        # the REF level last sent: (fly bit, None when no REF went; emergency)
        self._level: tuple[bool | None, bool] | None = None
        self._setting = 0          # LIMITS: the index in self.settings being set
        self._tries = 0            # LIMITS: sends of the current CONFIG (or of its CTRL)
        self._silent_since_s = 0.0
        self._warned = False
        self._out: list[tuple[Port, bytes]] = []
        self._events: list[SessionEvent] = []
        self._steps: dict[Step, Callable[[float], list[bytes]]] = {
            Step.NOTHING: lambda now: [],
            Step.WAKE: self._wake,
            Step.CONFIGURE: self._configure,
            Step.ACKNOWLEDGE: self._acknowledge,
            Step.FIRST_SETTING: lambda now: self._begin_setting(0, now),
            Step.SETTING_AGAIN: self._send_setting,
            Step.ACKNOWLEDGE_SETTING: self._acknowledge_setting,
            Step.ACKNOWLEDGE_SETTING_AGAIN: self._send_setting_ack,
            Step.NEXT_SETTING: lambda now: self._begin_setting(self._setting + 1, now),
            Step.RECONNECT: self._reconnect,
        }

    # -- what the caller reads ------------------------------------------------------------
    @property
    def state(self) -> SessionState:
        return self._state

    def datagrams_to_send(self) -> list[tuple[Port, bytes]]:
        """Everything queued since the last call, in order, with the drone's port it is for."""
        out, self._out = self._out, []
        return out

    def next_deadline_s(self) -> float:
        """When :meth:`handle_timer` is next due (``math.inf``: never). Read it again after
        every call. The no-navdata warning counts only while WAKING; in the other states the
        navdata timeout or the cycle comes first at the default settings."""
        if self._state is SessionState.FAILED:
            return math.inf
        warn = math.inf if self._warned else self._silent_since_s + self.no_navdata_warn_s
        if self._state is SessionState.WAKING:
            return min(warn, self._next_retry_s)
        lost = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self._state is SessionState.STREAMING:
            return min(lost, self._next_cycle_s)
        return min(lost, self._next_retry_s)

    def cycle_due(self, now_s: float) -> bool:
        """Would :meth:`handle_timer` at ``now_s`` send a scheduled REF/PCMD cycle (STREAMING,
        its time come, the navdata not timed out)? A caller that computes the command a cycle
        carries at the cycle's instant asks this first."""
        return (self._state is SessionState.STREAMING and self._started
                and now_s >= self._next_cycle_s - _EPS_S
                and now_s < self._last_rx_s + NAVDATA_TIMEOUT_S - _EPS_S)

    # -- inputs ---------------------------------------------------------------------------
    def start(self, now_s: float) -> list[SessionEvent]:
        """Begin: the first wake-up. Call once, before anything else."""
        if self._started:
            raise SessionUsageError("AR.Drone session: start() called twice")
        self._started = True
        self._silent_since_s = now_s
        self._connect(now_s)
        return self._take_events()

    def feed(self, data: bytes, now_s: float) -> list[SessionEvent]:
        """One datagram from the drone's navdata port. Undecodable ones are counted in
        ``stats.malformed``, stale ones (sequence not newer) in ``stats.dropped_sequence``."""
        self._check_usable("feed")
        try:
            packet = self._receiver.receive(data)
        except ArdroneError:
            self.stats.malformed += 1
            return []
        if packet is None:
            self.stats.dropped_sequence += 1
            return []
        self._on_navdata(packet, now_s)
        return self._take_events()

    def set_command(self, command: LinkCommand | None) -> None:
        """Make ``command`` the one the next cycle carries, sending nothing now (a caller that
        reads its newest command at the moment of each call)."""
        self._command = command

    def request(self, command: LinkCommand | None, now_s: float) -> list[SessionEvent]:
        """The daemon's newest command (a level: repeat freely). While STREAMING a change of
        the REF level (take off, land, emergency) goes out at once; anything else waits for
        the next cycle, and before STREAMING only the newest command is kept."""
        self._check_usable("request")
        self._command = command
        if self._state is SessionState.STREAMING and self._inputs_level(now_s) != self._level:
            self._send_cycle(now_s)
        return self._take_events()

    def handle_timer(self, now_s: float) -> list[SessionEvent]:
        """Whatever is due at ``now_s``: the warning, the navdata timeout, a resend or a cycle.
        Harmless when nothing is (or when FAILED)."""
        if not self._started or self._state is SessionState.FAILED:
            return []
        if not self._warned and now_s >= self._silent_since_s + self.no_navdata_warn_s - _EPS_S:
            self._warned = True
            self._events.append(NoNavdata(now_s, f"no navdata from {self.host}:"
                                                 f"{self.navdata_port} — is the drone's "
                                                 f"Wi-Fi joined?"))
        lost_s = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self._state is not SessionState.WAKING and now_s >= lost_s - _EPS_S:
            self._send_at(self._apply(Input.LOST, now_s))
        elif self._state is SessionState.STREAMING:
            if now_s >= self._next_cycle_s - _EPS_S:
                self._send_cycle(now_s, scheduled=True)
        elif now_s >= self._next_retry_s - _EPS_S:
            self._send_at(self._apply(resend_input(self._packet), now_s))
        return self._take_events()

    # -- the table ------------------------------------------------------------------------
    def _apply(self, event: Input, now_s: float) -> list[bytes]:
        """Take the transition for ``event`` (see :data:`.startup.TRANSITIONS`); the AT
        commands it calls for, in order."""
        row = TRANSITIONS.get((self._state, event))
        if row is None:
            return []
        new, step = row
        if step in (Step.SETTING_AGAIN, Step.ACKNOWLEDGE_SETTING_AGAIN) \
                and self._tries >= CONFIG_TRIES:
            self._fail(now_s, acked=step is Step.ACKNOWLEDGE_SETTING_AGAIN)
            return []
        if step in (Step.FIRST_SETTING, Step.NEXT_SETTING):
            index = 0 if step is Step.FIRST_SETTING else self._setting + 1
            if index >= len(self.settings):
                new, step = SessionState.STREAMING, Step.NOTHING
        commands = self._steps[step](now_s)
        self._enter(new, now_s)
        return commands

    def _enter(self, new: SessionState, now_s: float) -> None:
        if new is not self._state:
            self._events.append(StateChanged(self._state, new, now_s))
            self._state = new

    def _fail(self, now_s: float, *, acked: bool) -> None:
        key, value = self.settings[self._setting]
        what = "did not clear its acknowledgement of" if acked else "did not acknowledge"
        self.error = SettingNotAcknowledged(
            f"AR.Drone link: the drone at {self.host} {what} the setting {key} = {value!r} "
            f"after {self._tries} tries ({self._tries * STARTUP_RESEND_S:.1f} s); check the "
            f"drone's firmware (2.x) and the Wi-Fi, or set link.ardrone.send_control_limits "
            f"false and set {key} by hand", key, value, self._tries)
        self._enter(SessionState.FAILED, now_s)
        self._events.append(SessionFailed(now_s, self.error))

    # -- steps ----------------------------------------------------------------------------
    def _connect(self, now_s: float) -> None:
        self._encoder.reset()
        self._receiver.reset()
        self._packet = None
        self._level = None
        self._enter(SessionState.WAKING, now_s)
        self._wake(now_s)

    def _reconnect(self, now_s: float) -> list[bytes]:
        self.stats.timeouts += 1
        self._events.append(StatusChanged(now_s))
        self._connect(now_s)
        return []

    def _wake(self, now_s: float) -> list[bytes]:
        self._out.append((Port.NAVDATA, NAVDATA_WAKEUP))
        self.stats.sent += 1
        self.stats.wakeups += 1
        self._next_retry_s = now_s + WAKEUP_RESEND_S
        return []

    def _configure(self, now_s: float) -> list[bytes]:
        self._next_retry_s = now_s + STARTUP_RESEND_S
        return [self._encoder.config(NAVDATA_DEMO_KEY,
                                     "TRUE" if self.navdata_options is None else "FALSE")]

    def _acknowledge(self, now_s: float) -> list[bytes]:
        self._next_retry_s = now_s + STARTUP_RESEND_S
        return [self._encoder.ctrl(CTRL_MODE_ACK)]

    def _begin_setting(self, index: int, now_s: float) -> list[bytes]:
        self._setting, self._tries = index, 0
        return self._send_setting(now_s)

    def _send_setting(self, now_s: float) -> list[bytes]:
        """The current setting: CONFIG_IDS + CONFIG (one more try)."""
        self._tries += 1
        self._next_retry_s = now_s + STARTUP_RESEND_S
        key, value = self.settings[self._setting]
        self.stats.config_sent += 1
        return [self._encoder.config_ids(*CONFIG_IDS), self._encoder.config(key, value)]

    def _acknowledge_setting(self, now_s: float) -> list[bytes]:
        self._tries = 0
        return self._send_setting_ack(now_s)

    def _send_setting_ack(self, now_s: float) -> list[bytes]:
        """CTRL 5 for the current setting (one more try)."""
        self._tries += 1
        self._next_retry_s = now_s + STARTUP_RESEND_S
        return [self._encoder.ctrl(CTRL_MODE_ACK)]

    # -- navdata and the command cycle --------------------------------------------------------
    def _on_navdata(self, packet: NavdataPacket, now_s: float) -> None:
        self.stats.received += 1
        self.stats.last_navdata = packet
        self._packet = packet
        self._last_rx_s = self._silent_since_s = now_s
        self._warned = False
        commands: list[bytes] = []
        if packet.com_watchdog:
            self.stats.comwdg += 1
            commands.append(self._encoder.comwdg())
        was_streaming = self._state is SessionState.STREAMING
        commands += self._apply(classify(packet), now_s)
        if self._state is SessionState.STREAMING:
            self._events.append(_status_of(packet, now_s))
            if not was_streaming:
                self._send_cycle(now_s, commands)   # the first cycle at once
                return
        elif was_streaming:
            self._events.append(StatusChanged(now_s))
        if self._state is not SessionState.STREAMING and self._command is not None and \
                self._command.action in _STOPS:   # land or stop now, not after the settings
            ref = self._ref(now_s)
            commands += [] if ref is None else [ref]
        self._send_at(commands)

    def changes_level(self, command: LinkCommand | None) -> bool:
        """Would :meth:`request` with ``command`` send at once (a caller that need not wake
        for any other command: it goes out with the next cycle)? True unless STREAMING; a wake
        that :meth:`_fly_bit` finds needless sends nothing."""
        return self._state is not SessionState.STREAMING or ardrone_level(command) != self._level

    def _inputs_level(self, now_s: float) -> tuple[bool | None, bool]:
        """The REF level of the newest command: (fly bit, None: no REF; emergency)."""
        inputs = ardrone_inputs(self._command, self.tilt)
        return self._fly_bit(inputs.fly, now_s), inputs.emergency

    def _fly_bit(self, fly: bool, now_s: float) -> bool | None:
        """The fly bit (it takes a landed drone off; its absence lands a flying one): set for
        TAKEOFF; for FLY/HOVER only while navdata at most ``FLY_NAVDATA_MAX_AGE_S`` old says
        airborne, cleared when it says landed or stopped; else None: no REF, the drone keeps
        its state. A reset drone, or a fresh one on a dead one's address, is never taken off."""
        if not fly or (self._command is not None and self._command.action is LinkAction.TAKEOFF):
            return fly
        mode = DroneMode.UNKNOWN if self._packet is None else mode_from_navdata(self._packet)
        if mode in (DroneMode.LANDED, DroneMode.EMERGENCY):
            return False
        if mode.airborne and now_s - self._last_rx_s <= FLY_NAVDATA_MAX_AGE_S + _EPS_S:
            return True
        return None

    def _levels(self, now_s: float) -> list[bytes]:
        """REF and PCMD for the newest command: both are levels, resent every cycle (the REF
        left out while :meth:`_fly_bit` is unsure); the inputs worked out once for all three."""
        inputs = ardrone_inputs(self._command, self.tilt)   # clamps and zeroes NaN
        fly = self._fly_bit(inputs.fly, now_s)
        self._level = fly, inputs.emergency
        ref = self._ref(now_s, inputs, fly)
        return ([] if ref is None else [ref]) + [self._encoder.pcmd(inputs.tilt)]

    def _ref(self, now_s: float, inputs: ArdroneInputs | None = None,
             fly: bool | None = None) -> bytes | None:
        """The REF of the newest command's level (None: none, see :meth:`_fly_bit`); or of
        ``inputs`` and their ``fly`` bit."""
        if inputs is None:
            inputs = ardrone_inputs(self._command, self.tilt)
            fly = None if inputs.emergency else self._fly_bit(inputs.fly, now_s)
        if inputs.emergency:
            # bit 8 toggles the drone's emergency state: hold it only until navdata shows it
            in_emergency = self._packet is not None and self._packet.emergency
            return self._encoder.ref(fly=False, emergency=not in_emergency)
        return None if fly is None else self._encoder.ref(fly=fly)

    def _send_cycle(self, now_s: float, prefix: list[bytes] | None = None, *,
                    scheduled: bool = False) -> None:
        """One REF + PCMD. A scheduled cycle keeps the drift-free grid (the next is due one
        period after this one was, a late one skips ahead); any other restarts the period."""
        self._send_at((prefix or []) + self._levels(now_s))
        self.stats.cycles += 1
        self._next_cycle_s = (next_due_s(self._next_cycle_s, self.period_s, now_s, _EPS_S)
                              if scheduled else now_s + self.period_s)

    def _send_at(self, commands: list[bytes]) -> None:
        for datagram in pack_own(commands):
            self._out.append((Port.AT, datagram))
            self.stats.sent += 1
        self.stats.at_commands += len(commands)

    def _take_events(self) -> list[SessionEvent]:
        events, self._events = self._events, []
        return events

    def _check_usable(self, what: str) -> None:
        if not self._started:
            raise SessionUsageError(f"AR.Drone session: {what}() before start()")
        if self._state is SessionState.FAILED:
            raise SessionUsageError(f"AR.Drone session: {what}() after the session failed: "
                                    f"{self.error}")

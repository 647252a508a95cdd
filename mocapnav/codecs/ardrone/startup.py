"""The AR.Drone client's lifecycle: its states and every transition, in one table.

Everything that moves :class:`~mocapnav.codecs.ardrone.session.ArdroneSession` from one state
to another lives here (in the manner of h11's ``_state.py``), so the start-up can be checked
line by line against the AR.Drone SDK's developer guide and its navdata client: the wake-up to
the navdata port, ``general:navdata_demo`` out of bootstrap mode, and the configuration
handshake (a CONFIG, the command-ACK bit ``ARDRONE_COMMAND_MASK`` (bit 6) in the navdata state
word, ``AT*CTRL=seq,5,0`` (``ACK_CONTROL_MODE``), the bit clearing).

A navdata packet is one of four :class:`Input` values: demo navdata or not (the demo option
present and the bootstrap bit clear) times the command-ACK bit. The resend timer is an input
too, split by the ACK bit of the newest packet, and so is the navdata timeout.
"""

from __future__ import annotations

import enum

from mocapnav.codecs.ardrone.navdata import NavdataPacket

__all__ = ["TRANSITIONS", "Input", "SessionState", "Step", "classify", "resend_input"]


class SessionState(enum.Enum):
    """Where the client is."""

    WAKING = "waking"                # 01 00 00 00 -> 5554, resent until navdata arrives
    CONFIGURING = "configuring"      # bootstrap navdata: CONFIG general:navdata_demo sent
    ACKNOWLEDGING = "acknowledging"  # its ACK bit seen: CTRL 5 sent, until demo navdata
    LIMITS = "limits"                # one setting's CONFIG_IDS + CONFIG sent, until its ACK bit
    LIMITS_ACKNOWLEDGING = "limits_acknowledging"  # its ACK seen: CTRL 5 sent, until it clears
    STREAMING = "streaming"          # demo navdata -> status; REF + PCMD every period
    FAILED = "failed"                # a setting was never acknowledged: the session is over


class Input(enum.Enum):
    """What happened to the session."""

    BOOTSTRAP = "bootstrap"            # a packet without demo navdata, ACK bit clear
    BOOTSTRAP_ACK = "bootstrap+ack"    # a packet without demo navdata, ACK bit set
    DEMO = "demo"                      # demo navdata, ACK bit clear
    DEMO_ACK = "demo+ack"              # demo navdata, ACK bit set
    RESEND = "resend"                  # the resend timer; the newest packet's ACK bit clear
    RESEND_ACK = "resend+ack"          # the resend timer; the newest packet's ACK bit set
    LOST = "lost"                      # no valid navdata for NAVDATA_TIMEOUT_S


class Step(enum.Enum):
    """What a transition sends (every AT command carries the next sequence number)."""

    NOTHING = "nothing"
    WAKE = "wake"                      # the wake-up to the navdata port
    CONFIGURE = "configure"            # AT*CONFIG "general:navdata_demo","TRUE"
    ACKNOWLEDGE = "acknowledge"        # AT*CTRL=seq,5,0
    FIRST_SETTING = "first_setting"    # AT*CONFIG_IDS + AT*CONFIG of the first setting
    SETTING_AGAIN = "setting_again"    # the same again (CONFIG_TRIES sends: FAILED)
    ACKNOWLEDGE_SETTING = "acknowledge_setting"  # AT*CTRL=seq,5,0; its tries start over
    ACKNOWLEDGE_SETTING_AGAIN = "acknowledge_setting_again"  # (CONFIG_TRIES sends: FAILED)
    NEXT_SETTING = "next_setting"      # AT*CONFIG_IDS + AT*CONFIG of the next setting
    RECONNECT = "reconnect"            # start over: AT seq 1, any navdata sequence, wake-up


_S, _I, _T = SessionState, Input, Step

TRANSITIONS: dict[tuple[SessionState, Input], tuple[SessionState, Step]] = {
    # the wake-up is answered by navdata: bootstrap (configure demo mode), or already demo
    (_S.WAKING, _I.BOOTSTRAP): (_S.CONFIGURING, _T.CONFIGURE),
    (_S.WAKING, _I.BOOTSTRAP_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.WAKING, _I.DEMO): (_S.LIMITS, _T.FIRST_SETTING),
    (_S.WAKING, _I.DEMO_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.WAKING, _I.RESEND): (_S.WAKING, _T.WAKE),
    (_S.WAKING, _I.RESEND_ACK): (_S.WAKING, _T.WAKE),
    # CONFIG navdata_demo sent: its ACK bit is answered with CTRL 5
    (_S.CONFIGURING, _I.BOOTSTRAP_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.CONFIGURING, _I.DEMO_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.CONFIGURING, _I.RESEND): (_S.CONFIGURING, _T.CONFIGURE),
    (_S.CONFIGURING, _I.RESEND_ACK): (_S.CONFIGURING, _T.CONFIGURE),
    (_S.CONFIGURING, _I.LOST): (_S.WAKING, _T.RECONNECT),
    # CTRL 5 sent: demo navdata with the bit clear ends the handshake
    (_S.ACKNOWLEDGING, _I.DEMO): (_S.LIMITS, _T.FIRST_SETTING),
    (_S.ACKNOWLEDGING, _I.RESEND_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.ACKNOWLEDGING, _I.RESEND): (_S.CONFIGURING, _T.CONFIGURE),   # cleared, still no demo
    (_S.ACKNOWLEDGING, _I.LOST): (_S.WAKING, _T.RECONNECT),
    # a setting sent: its ACK bit is answered with CTRL 5
    (_S.LIMITS, _I.DEMO_ACK): (_S.LIMITS_ACKNOWLEDGING, _T.ACKNOWLEDGE_SETTING),
    (_S.LIMITS, _I.RESEND): (_S.LIMITS, _T.SETTING_AGAIN),
    (_S.LIMITS, _I.RESEND_ACK): (_S.LIMITS, _T.SETTING_AGAIN),
    (_S.LIMITS, _I.BOOTSTRAP): (_S.CONFIGURING, _T.CONFIGURE),       # the drone rebooted
    (_S.LIMITS, _I.BOOTSTRAP_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.LIMITS, _I.LOST): (_S.WAKING, _T.RECONNECT),
    # CTRL 5 for a setting sent: the bit clearing completes it
    (_S.LIMITS_ACKNOWLEDGING, _I.DEMO): (_S.LIMITS, _T.NEXT_SETTING),
    (_S.LIMITS_ACKNOWLEDGING, _I.RESEND): (_S.LIMITS_ACKNOWLEDGING, _T.ACKNOWLEDGE_SETTING_AGAIN),
    (_S.LIMITS_ACKNOWLEDGING, _I.RESEND_ACK): (_S.LIMITS_ACKNOWLEDGING,
                                               _T.ACKNOWLEDGE_SETTING_AGAIN),
    (_S.LIMITS_ACKNOWLEDGING, _I.BOOTSTRAP): (_S.CONFIGURING, _T.CONFIGURE),
    (_S.LIMITS_ACKNOWLEDGING, _I.BOOTSTRAP_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.LIMITS_ACKNOWLEDGING, _I.LOST): (_S.WAKING, _T.RECONNECT),
    # streaming: bootstrap navdata again means the drone rebooted; silence means it is gone
    (_S.STREAMING, _I.BOOTSTRAP): (_S.CONFIGURING, _T.CONFIGURE),
    (_S.STREAMING, _I.BOOTSTRAP_ACK): (_S.ACKNOWLEDGING, _T.ACKNOWLEDGE),
    (_S.STREAMING, _I.LOST): (_S.WAKING, _T.RECONNECT),
}
"""(state, input) -> (next state, what it sends). Every pair not listed leaves the state as it
is and sends nothing (e.g. a packet without the awaited ACK bit; the resend timer is not armed
while STREAMING, nor the navdata timeout while WAKING; FAILED has no way out). Two rules
complete the table: LIMITS with no setting left to send is STREAMING at once (no settings at
all, or the last one acknowledged), and a setting's step ``*_AGAIN`` after ``CONFIG_TRIES``
sends is FAILED instead."""


def classify(packet: NavdataPacket) -> Input:
    """The input a navdata packet is: demo navdata or not, ACK bit set or not."""
    demo_ready = packet.demo is not None and not packet.bootstrap
    if demo_ready:
        return Input.DEMO_ACK if packet.command_ack else Input.DEMO
    return Input.BOOTSTRAP_ACK if packet.command_ack else Input.BOOTSTRAP


def resend_input(newest: NavdataPacket | None) -> Input:
    """The resend timer's input, after the newest packet of this connection (None: none yet)."""
    return Input.RESEND_ACK if newest is not None and newest.command_ack else Input.RESEND

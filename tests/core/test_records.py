"""core/records.py: a fast constructor makes the very value the class's own __init__ does
(equal, same hash and repr, frozen), for every class the per-frame paths build with one,
and refuses a class for which skipping __init__ would not be the same."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import pytest

from mocapnav.codecs.ardrone.at_decoder import AtPcmd, AtRef
from mocapnav.codecs.natnet import Frame, RigidBody
from mocapnav.codecs.natnet.session import FrameReceived, _new_frame_received
from mocapnav.core import tilt, types
from mocapnav.core.records import fast_new
from mocapnav.core.types import (
    BodyPose,
    Estimate,
    LinkAction,
    LinkCommand,
    MocapFrame,
    VelocityCommand,
)

V3 = (0.1, -0.2, 0.3)
CASES = [
    (types.new_body_pose, BodyPose, ("drone", V3, (0.0, 0.0, 0.0, 1.0), 0.5, False, 7)),
    (types.new_mocap_frame, MocapFrame, (1.25, 9, (BodyPose("a", V3, (0, 0, 0, 1), 0.0),),
                                         3.5)),
    (types.new_estimate, Estimate, (1.0, V3, 0.2, V3, 0.01, V3, 1e-4, V3, 1e-3, True, 0.9)),
    (types.new_velocity_command, VelocityCommand, (V3, -0.4)),
    (types.new_link_command, LinkCommand, (LinkAction.FLY, VelocityCommand(V3, 0.1), None,
                                           1.5)),
    (tilt.new_tilt_command, tilt.TiltCommand, (0.1, -0.2, 0.3, -0.4, False)),
    (tilt._new_ardrone_inputs, tilt.ArdroneInputs, (True, False, tilt.HOVER)),
    (_new_frame_received, FrameReceived, (Frame(3, (RigidBody(1, V3, (0, 0, 0, 1)),)),
                                          {1: "drone"}, 2.0, 1000000)),
    # subclasses of a frozen dataclass (the AT decoder's fast path builds these)
    (fast_new(AtRef), AtRef, (7, 0x11540200)),
    (fast_new(AtPcmd), AtPcmd, (8, 1, 0.1, -0.2, 0.3, -0.4)),
]


@pytest.mark.parametrize("make, cls, args", CASES, ids=[c[1].__name__ for c in CASES])
def test_the_fast_constructor_makes_the_classes_own_value(make, cls, args) -> None:
    fast, slow = make(*args), cls(*args)
    assert type(fast) is cls
    assert fast == slow and repr(fast) == repr(slow)
    try:
        want = hash(slow)
    except TypeError:                     # a field that is not hashable (a mapping)
        with pytest.raises(TypeError):
            hash(fast)
    else:
        assert hash(fast) == want
    assert dataclasses.astuple(fast) == dataclasses.astuple(slow)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(fast, dataclasses.fields(cls)[0].name, None)


def test_every_field_is_required_positionally() -> None:
    with pytest.raises(TypeError):
        types.new_body_pose("drone", V3, (0.0, 0.0, 0.0, 1.0), 0.5)   # the defaults too


def test_a_class_where_init_does_more_is_refused() -> None:
    @dataclass(frozen=True)
    class NoSlots:
        x: float

    @dataclass(slots=True)
    class NotFrozen:
        x: float

    @dataclass(frozen=True, slots=True)
    class Checks:
        x: float

        def __post_init__(self) -> None:
            if self.x < 0:
                raise ValueError("x < 0")

    @dataclass(frozen=True, slots=True)
    class Hidden:
        x: float
        y: float = field(init=False, default=0.0)

    @dataclass(frozen=True, slots=True)
    class Init:
        x: float
        scale: dataclasses.InitVar[float] = 1.0

    class Plain:
        __slots__ = ("x",)

    for cls in (NoSlots, NotFrozen, Checks, Hidden, Init, Plain):
        with pytest.raises(TypeError):
            fast_new(cls)

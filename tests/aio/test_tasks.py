"""Failures out of task groups are reported as themselves."""

from __future__ import annotations

import asyncio

import pytest

from mocapnav.aio.tasks import first_leaf, leaves
from mocapnav.errors import LinkError


def test_leaves_flatten_nested_groups_in_order() -> None:
    a, b, c = ValueError("a"), LinkError("b"), KeyError("c")
    group = ExceptionGroup("outer", [a, ExceptionGroup("inner", [b, c])])
    assert leaves(group) == [a, b, c] and leaves(a) == [a]
    assert first_leaf(group, LinkError) is b and first_leaf(group, OSError) is None
    assert first_leaf(a) is a


def test_a_task_group_failure_is_found_inside_the_group() -> None:
    async def fails() -> None:
        raise LinkError("the vehicle closed the connection")

    async def main() -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(fails())
            tg.create_task(asyncio.sleep(10))

    with pytest.raises(ExceptionGroup) as info:
        asyncio.run(main())
    assert str(first_leaf(info.value, Exception)) == "the vehicle closed the connection"

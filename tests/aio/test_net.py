"""Both networks behave alike: datagrams with sender addresses, bounded receive queues,
streams with end-of-stream, refused connections."""

from __future__ import annotations

import asyncio

import pytest

from mocapnav.aio.net import (
    RX_BURST,
    RX_QUEUE_DATAGRAMS,
    MemoryNetwork,
    NetError,
    SocketNetwork,
)

NETS = [pytest.param(SocketNetwork, id="sockets"), pytest.param(MemoryNetwork, id="memory")]


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_datagrams_carry_sender(make) -> None:
    net = make()
    a = await net.datagram()
    b = await net.datagram()
    a.send(b"hello", b.local_addr)
    data, sender = await asyncio.wait_for(b.recv(), 2)
    assert data == b"hello" and sender == a.local_addr
    b.send(b"back", sender)
    assert (await asyncio.wait_for(a.recv(), 2))[0] == b"back"
    a.close()
    b.close()
    with pytest.raises(NetError):
        await b.recv()


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_receive_queue_is_bounded(make) -> None:
    net = make()
    a = await net.datagram()
    b = await net.datagram()
    n = RX_QUEUE_DATAGRAMS + 10
    for i in range(n):
        a.send(i.to_bytes(4, "little"), b.local_addr)
    for _ in range(200):               # let every datagram arrive
        await asyncio.sleep(0.001)
        if len(b._rx) + b.dropped >= n:
            break
    assert len(b._rx) <= RX_QUEUE_DATAGRAMS
    if make is MemoryNetwork:  # the kernel may drop some of a burst itself; memory never does
        assert b.dropped == 10 and len(b._rx) == RX_QUEUE_DATAGRAMS
        first, _ = b.recv_nowait()
        assert int.from_bytes(first, "little") == 10   # the oldest were dropped
    a.close()
    b.close()


@pytest.mark.asyncio
async def test_a_flood_from_one_sender_evicts_its_own_datagrams_not_the_stream() -> None:
    """Issue 16, finding 6: a full queue drops the oldest datagram of the sender holding most
    of it, so one real datagram amid a flood survives it."""
    net = MemoryNetwork()
    flood, real, me = await net.datagram(), await net.datagram(), await net.datagram()
    for _ in range(RX_QUEUE_DATAGRAMS - 1):
        flood.send(b"junk", me.local_addr)
    real.send(b"frame", me.local_addr)
    for _ in range(5 * RX_QUEUE_DATAGRAMS):       # the flood goes on, the queue stays full
        flood.send(b"junk", me.local_addr)
    await asyncio.sleep(0)                        # delivered (in order) by the loop
    assert me.dropped == 5 * RX_QUEUE_DATAGRAMS
    got = [me.recv_nowait() for _ in range(RX_QUEUE_DATAGRAMS)]
    assert [d for d, a in got if a == real.local_addr] == [b"frame"]
    assert me.recv_nowait() is None
    for ch in (flood, real, me):
        ch.close()


@pytest.mark.asyncio
async def test_a_busy_channel_lets_the_other_tasks_run() -> None:
    """A reader of a channel that never runs dry yields to the event loop every RX_BURST
    datagrams: another task gets its turn amid a flood."""
    net = MemoryNetwork()
    a, b = await net.datagram(), await net.datagram()
    for _ in range(RX_QUEUE_DATAGRAMS):
        a.send(b"x", b.local_addr)
    await asyncio.sleep(0)
    turns = 0

    async def other() -> None:
        nonlocal turns
        while True:
            turns += 1
            await asyncio.sleep(0)

    task = asyncio.create_task(other())
    await asyncio.sleep(0)
    before = turns
    for _ in range(4 * RX_BURST):
        await b.recv()
    assert turns - before >= 3
    task.cancel()
    a.close()
    b.close()


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_streams(make) -> None:
    net = make()

    async def echo(stream) -> None:
        while data := await stream.read():
            stream.write(data.upper())

    server = await net.serve(("127.0.0.1", 0), echo)
    c = await net.connect(server.local_addr)
    c.write(b"abc")
    got = b""
    while len(got) < 3:
        got += await asyncio.wait_for(c.read(), 2)
    assert got == b"ABC"
    c.close()
    server.close()


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_connect_refused(make) -> None:
    net = make()
    server = await net.serve(("127.0.0.1", 0), lambda s: asyncio.sleep(0))
    addr = server.local_addr
    server.close()
    await asyncio.sleep(0.01)
    with pytest.raises(NetError):
        await net.connect(addr)


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_each_hands_over_every_datagram_in_order_then_ends_with_the_close(make) -> None:
    net = make()
    a = await net.datagram()
    b = await net.datagram()
    a.send(b"queued", b.local_addr)          # arrives before each() runs: handed over first
    await asyncio.sleep(0.05)
    got: list[tuple[bytes, tuple]] = []
    reader = asyncio.get_running_loop().create_task(b.each(lambda d, s: got.append((d, s))))
    await asyncio.sleep(0)
    for i in range(3):
        a.send(b"%d" % i, b.local_addr)
    for _ in range(100):
        if len(got) == 4:
            break
        await asyncio.sleep(0.01)
    assert got == [(b"queued", a.local_addr), (b"0", a.local_addr), (b"1", a.local_addr),
                   (b"2", a.local_addr)]
    b.close()
    with pytest.raises(NetError):
        await asyncio.wait_for(reader, 2)
    a.close()


@pytest.mark.asyncio
async def test_each_raises_the_handlers_error_and_reads_nothing_after_it() -> None:
    net = MemoryNetwork()
    a, b = await net.datagram(), await net.datagram()
    seen: list[bytes] = []

    def handle(data: bytes, sender: tuple) -> None:
        seen.append(data)
        if data == b"bad":
            raise ValueError("cannot read it")

    reader = asyncio.get_running_loop().create_task(b.each(handle))
    await asyncio.sleep(0)
    for d in (b"ok", b"bad", b"after"):
        a.send(d, b.local_addr)          # in memory: handled inside send, which never raises
    with pytest.raises(ValueError, match="cannot read it"):
        await asyncio.wait_for(reader, 2)
    assert seen == [b"ok", b"bad"]


@pytest.mark.asyncio
async def test_a_held_memory_network_delivers_on_release_in_sending_order() -> None:
    net = MemoryNetwork()
    a, b, c = await net.datagram(), await net.datagram(), await net.datagram()
    got: list[bytes] = []
    loop = asyncio.get_running_loop()
    readers = [loop.create_task(ch.each(lambda d, s: got.append(d))) for ch in (b, c)]
    await asyncio.sleep(0)
    a.send(b"now", b.local_addr)
    assert got == [b"now"]                     # inside send: no loop iteration in between
    net.hold()
    a.send(b"first", c.local_addr)
    a.send(b"second", b.local_addr)
    assert got == [b"now"]
    net.release()
    assert got == [b"now", b"first", b"second"]
    for t in readers:
        t.cancel()

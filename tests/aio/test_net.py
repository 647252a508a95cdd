"""Both networks behave alike: datagrams with sender addresses, bounded receive queues,
streams with end-of-stream, refused connections."""

from __future__ import annotations

import asyncio

import pytest

from mocapnav.aio.net import (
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

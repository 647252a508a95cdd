"""The network the adapters and the simulator's endpoints talk over: real sockets, or memory.

Both implement :class:`Network`: datagram channels (UDP) and byte streams (TCP). With
:class:`SocketNetwork` the bytes cross the kernel (loopback or a lab network); with
:class:`MemoryNetwork` they are handed over inside the process, on the same event loop, so
``--fast`` runs the very same codecs and adapters on a simulated clock.

Buffers are bounded: a datagram channel keeps at most ``RX_QUEUE_DATAGRAMS`` unread datagrams
(when full, the oldest of the sender holding most of them is dropped and counted, like a full
socket buffer, but a flood from one sender evicts its own datagrams, not the real stream's),
and its reader yields to the event loop after ``RX_BURST`` datagrams in a row; a memory
stream at most
``STREAM_BUFFER_BYTES`` unread bytes (the writer is then told the peer is too slow).

A reader either awaits :meth:`DatagramChannel.recv` in a loop or hands the channel a function
with :meth:`DatagramChannel.each`, called with every datagram as it arrives (in the memory
network, inside the sender's ``send``; on a socket, from the transport's callback), as an
asyncio protocol's ``datagram_received`` is: no task wakes up per datagram.
"""

from __future__ import annotations

import abc
import asyncio
import collections
import socket
from collections.abc import Awaitable, Callable
from typing import NoReturn

Addr = tuple[str, int]
DatagramHandler = Callable[[bytes, Addr], object]

RX_QUEUE_DATAGRAMS = 256
RX_BURST = 64   # datagrams read in a row from a busy channel before recv() yields once
STREAM_BUFFER_BYTES = 1 << 20
LOOPBACK = "127.0.0.1"


class NetError(OSError):
    """A network operation failed (refused, reset, address in use...)."""


def resolve_host(host: str) -> str:
    """The numeric address of ``host`` (a name, an IPv4 or an IPv6 address), IPv4 preferred;
    NetError when it does not resolve. Blocks for the resolver: call it before the flight."""
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as e:
        raise NetError(f"cannot resolve host {host!r}: {getattr(e, 'strerror', None) or e}"
                       ) from None
    infos.sort(key=lambda info: info[0] != socket.AF_INET)
    return str(infos[0][4][0])


def is_ipv6(host: str) -> bool:
    return ":" in host


def bind_address(peer_host: str) -> str:
    """The local address to bind for talking to ``peer_host`` (a numeric address): the
    loopback for a loopback peer, else every interface of the peer's family."""
    if is_ipv6(peer_host):
        return "::1" if peer_host == "::1" else "::"
    return LOOPBACK if peer_host.startswith("127.") else "0.0.0.0"


class DatagramChannel(abc.ABC):
    """One bound UDP endpoint."""

    def __init__(self) -> None:
        self._rx: collections.deque[tuple[bytes, Addr]] = collections.deque()
        self._held: dict[Addr, int] = {}   # datagrams in the queue, per sender
        self._burst = 0                    # read in a row without waiting
        self._waiter: asyncio.Future[None] | None = None
        self._reader: DatagramHandler | None = None      # each()'s, while it runs
        self._reader_done: asyncio.Future[None] | None = None
        self.dropped = 0
        self.closed = False

    @property
    @abc.abstractmethod
    def local_addr(self) -> Addr: ...

    @abc.abstractmethod
    def send(self, data: bytes, addr: Addr) -> None: ...

    def _deliver(self, data: bytes, addr: Addr) -> None:
        if self.closed:
            return
        reader = self._reader
        if reader is not None:   # each()'s handler, run here rather than in a closure of it
            done = self._reader_done
            if not done.done():  # type: ignore[union-attr]
                try:
                    reader(data, addr)
                except Exception as exc:  # noqa: BLE001 - raised by each() in its task
                    done.set_exception(exc)  # type: ignore[union-attr]
            return
        if len(self._rx) >= RX_QUEUE_DATAGRAMS:
            self._make_room()
            self.dropped += 1
        self._rx.append((data, addr))
        self._held[addr] = self._held.get(addr, 0) + 1
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def _make_room(self) -> None:
        """The queue is full: drop the oldest datagram of the sender holding most of it."""
        held, rx = self._held, self._rx
        top = max(held, key=held.__getitem__)
        for i, (_, sender) in enumerate(rx):
            if sender == top:
                del rx[i]
                break
        self._release(top)

    def _release(self, addr: Addr) -> None:
        n = self._held[addr] - 1
        if n:
            self._held[addr] = n
        else:
            del self._held[addr]

    def _take(self) -> tuple[bytes, Addr]:
        got = self._rx.popleft()
        self._release(got[1])
        return got

    async def recv(self) -> tuple[bytes, Addr]:
        """The next datagram and its sender; raises NetError once closed. After ``RX_BURST``
        datagrams in a row with no wait, the event loop runs once first (bounded reads per
        wake-up: a flood cannot keep the other tasks from running)."""
        if self._burst >= RX_BURST and self._rx:
            self._burst = 0
            await asyncio.sleep(0)
        while not self._rx:
            self._burst = 0
            if self.closed:
                raise NetError("datagram channel closed")
            self._waiter = asyncio.get_running_loop().create_future()
            await self._waiter
        self._burst += 1
        return self._take()

    def recv_nowait(self) -> tuple[bytes, Addr] | None:
        return self._take() if self._rx else None

    async def each(self, handle: DatagramHandler) -> NoReturn:
        """Call ``handle(data, sender)`` with every datagram, as it arrives (those already
        queued first), until the channel closes (NetError, as :meth:`recv` raises) or ``handle``
        raises (then that error; the datagrams after it are dropped). The same datagrams in the
        same order as a loop of :meth:`recv`, without a task's wake-up per datagram; a handler
        must not wait (it runs inside the sender's ``send`` on the memory network)."""
        while self._rx:
            data, addr = self._take()
            handle(data, addr)
        if self.closed:
            raise NetError("datagram channel closed")
        done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        # _deliver calls handle while done is not done, and hands done what handle raised
        self._reader, self._reader_done = handle, done
        try:
            await done
        finally:
            self._reader = self._reader_done = None
        raise AssertionError("unreachable: each() ends only with an error")

    @property
    def queued(self) -> int:
        """Datagrams received and not yet read."""
        return len(self._rx)

    def join_multicast(self, group: str, iface: str = "0.0.0.0") -> bool:
        """Join an IPv4 multicast group on the interface with address ``iface``; False when
        the channel has no kernel socket (in memory, a group is just an address)."""
        return False

    def close(self) -> None:
        self.closed = True
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)
        d = self._reader_done
        if d is not None and not d.done():
            d.set_exception(NetError("datagram channel closed"))


class ByteStream(abc.ABC):
    """One connected TCP stream."""

    @abc.abstractmethod
    async def read(self, max_bytes: int = 65536) -> bytes:
        """Some bytes (b"" at end of stream)."""

    @abc.abstractmethod
    def write(self, data: bytes) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    @property
    @abc.abstractmethod
    def peer_addr(self) -> Addr: ...


StreamHandler = Callable[[ByteStream], Awaitable[None]]


class Server(abc.ABC):
    @property
    @abc.abstractmethod
    def local_addr(self) -> Addr: ...

    @abc.abstractmethod
    def close(self) -> None: ...


class Network(abc.ABC):
    @abc.abstractmethod
    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel: ...

    @abc.abstractmethod
    async def connect(self, remote: Addr) -> ByteStream: ...

    @abc.abstractmethod
    async def serve(self, local: Addr, handler: StreamHandler) -> Server: ...

    def hold(self) -> None:
        """Hold back the datagrams sent from now on until :meth:`release` (in memory: see
        :class:`MemoryNetwork`; real sockets send at once, so nothing to do)."""

    def release(self) -> None:
        """Deliver what :meth:`hold` held back, in the order it was sent."""


# -- real sockets -------------------------------------------------------------------------------
class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, channel: _SocketDatagram) -> None:
        self.channel = channel

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        self.channel._deliver(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        self.channel.errors += 1   # e.g. ICMP port unreachable on loopback: the peer is gone


class _SocketDatagram(DatagramChannel):
    def __init__(self) -> None:
        super().__init__()
        self.transport: asyncio.DatagramTransport | None = None
        self.errors = 0

    @property
    def local_addr(self) -> Addr:
        assert self.transport is not None
        a = self.transport.get_extra_info("sockname")
        return (a[0], a[1])

    def send(self, data: bytes, addr: Addr) -> None:
        if self.transport is not None and not self.closed:
            self.transport.sendto(data, addr)

    def join_multicast(self, group: str, iface: str = "0.0.0.0") -> bool:
        sock = self.transport.get_extra_info("socket") if self.transport is not None else None
        if sock is None:
            return False
        mreq = socket.inet_aton(group) + socket.inet_aton(iface)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        return True

    def close(self) -> None:
        super().close()
        if self.transport is not None:
            self.transport.close()


class _SocketStream(ByteStream):
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._r, self._w = reader, writer
        p = writer.get_extra_info("peername") or ("", 0)
        self._peer = (p[0], p[1])

    async def read(self, max_bytes: int = 65536) -> bytes:
        try:
            return await self._r.read(max_bytes)
        except (ConnectionError, OSError):
            return b""

    def write(self, data: bytes) -> None:
        if self._w.is_closing():
            raise NetError("stream closed")
        if self._w.transport.get_write_buffer_size() > STREAM_BUFFER_BYTES:
            raise NetError("peer too slow: write buffer full")
        self._w.write(data)

    def close(self) -> None:
        self._w.close()

    @property
    def peer_addr(self) -> Addr:
        return self._peer


class _SocketServer(Server):
    def __init__(self, server: asyncio.base_events.Server) -> None:
        self._s = server

    @property
    def local_addr(self) -> Addr:
        a = self._s.sockets[0].getsockname()
        return (a[0], a[1])

    def close(self) -> None:
        self._s.close()


class SocketNetwork(Network):
    """Real UDP/TCP sockets."""

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel:
        loop = asyncio.get_running_loop()
        ch = _SocketDatagram()
        family = socket.AF_INET6 if is_ipv6(local[0]) else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            if reuse_port:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(local)
            sock.setblocking(False)
            transport, _ = await loop.create_datagram_endpoint(lambda: _UdpProtocol(ch),
                                                               sock=sock)
        except OSError as e:
            sock.close()
            raise NetError(f"cannot bind UDP {local[0]}:{local[1]}: {e.strerror or e}") from e
        ch.transport = transport  # type: ignore[assignment]
        return ch

    async def connect(self, remote: Addr) -> ByteStream:
        try:
            r, w = await asyncio.open_connection(remote[0], remote[1])
        except OSError as e:
            raise NetError(f"cannot connect to {remote[0]}:{remote[1]}: "
                           f"{e.strerror or e}") from e
        return _SocketStream(r, w)

    async def serve(self, local: Addr, handler: StreamHandler) -> Server:
        async def on_client(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
            stream = _SocketStream(r, w)
            try:
                await handler(stream)
            finally:
                stream.close()

        try:
            s = await asyncio.start_server(on_client, local[0], local[1], reuse_address=True)
        except OSError as e:
            raise NetError(f"cannot listen on TCP {local[0]}:{local[1]}: "
                           f"{e.strerror or e}") from e
        return _SocketServer(s)


# -- in memory ----------------------------------------------------------------------------------
class _MemoryDatagram(DatagramChannel):
    def __init__(self, net: MemoryNetwork, addr: Addr) -> None:
        super().__init__()
        self._net, self._addr = net, addr

    @property
    def local_addr(self) -> Addr:
        return self._addr

    def send(self, data: bytes, addr: Addr) -> None:
        if self.closed:
            return
        net = self._net
        if net.blocked and (addr in net.blocked or self._addr in net.blocked):
            return   # an outage: lost on the way, both ways
        peer = net._udp.get(addr)
        if peer is not None:
            # the receiver's own copy of the bytes (bytes of bytes is the same object)
            if type(data) is not bytes:
                data = bytes(data)
            # to the receiver at once (a call_soon of the delivery cost a loop iteration of
            # its own before the reader's), or when the network's hold is released
            held = net._held
            if held is None:
                peer._deliver(data, self._addr)
            else:
                held.append((peer, data, self._addr))

    def close(self) -> None:
        super().close()
        self._net._udp.pop(self._addr, None)


class _MemoryStream(ByteStream):
    def __init__(self, peer_addr: Addr) -> None:
        self._buf = bytearray()
        self._eof = False
        self._waiter: asyncio.Future[None] | None = None
        self.other: _MemoryStream | None = None
        self._peer = peer_addr

    def _feed(self, data: bytes) -> None:
        if len(self._buf) + len(data) > STREAM_BUFFER_BYTES:
            raise NetError("peer too slow: stream buffer full")
        self._buf += data
        self._wake()

    def _wake(self) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    async def read(self, max_bytes: int = 65536) -> bytes:
        while not self._buf and not self._eof:
            self._waiter = asyncio.get_running_loop().create_future()
            await self._waiter
        data = bytes(self._buf[:max_bytes])
        del self._buf[:max_bytes]
        return data

    def write(self, data: bytes) -> None:
        if self._eof or self.other is None or self.other._eof:
            raise NetError("stream closed")
        self.other._feed(bytes(data))

    def close(self) -> None:
        for s in (self, self.other):
            if s is not None:
                s._eof = True
                s._wake()

    @property
    def peer_addr(self) -> Addr:
        return self._peer


class _MemoryServer(Server):
    def __init__(self, net: MemoryNetwork, addr: Addr, handler: StreamHandler) -> None:
        self._net, self._addr, self.handler = net, addr, handler
        self.tasks: set[asyncio.Task] = set()

    @property
    def local_addr(self) -> Addr:
        return self._addr

    def close(self) -> None:
        self._net._tcp.pop(self._addr, None)
        for t in list(self.tasks):
            t.cancel()


class MemoryNetwork(Network):
    """An in-process network: addresses are plain keys; nothing leaves the process.

    A datagram reaches the receiving channel inside ``send`` (a reader in
    :meth:`DatagramChannel.each` runs there), unless the network is held
    (:meth:`hold`): the simulator holds it while it hands a frame to its subscribers, so the
    daemon reads the frame after all of them, as it did when each datagram was delivered on a
    later loop iteration.

    Faults (the fault campaigns): a datagram sent to or from an address in :attr:`blocked` is
    lost (a link outage, both ways); :meth:`spoof` delivers one with a forged source address
    (what a raw socket does on a real network)."""

    def __init__(self) -> None:
        self._udp: dict[Addr, _MemoryDatagram] = {}
        self._tcp: dict[Addr, _MemoryServer] = {}
        self._next_port = 40000
        self.blocked: set[Addr] = set()
        self._held: list[tuple[_MemoryDatagram, bytes, Addr]] | None = None

    def hold(self) -> None:
        if self._held is None:
            self._held = []

    def release(self) -> None:
        held, self._held = self._held, None
        for peer, data, src in held or ():
            peer._deliver(data, src)

    def spoof(self, data: bytes, src: Addr, dst: Addr) -> None:
        """Deliver ``data`` to the channel bound at ``dst`` as if ``src`` had sent it (a
        forger elsewhere on the network: :attr:`blocked` does not stop it)."""
        peer = self._udp.get(dst)
        if peer is not None:
            asyncio.get_running_loop().call_soon(peer._deliver, bytes(data), src)

    def _port(self, addr: Addr, table: dict) -> Addr:
        if addr[1] != 0:
            if addr in table:
                raise NetError(f"address in use: {addr[0]}:{addr[1]}")
            return addr
        while (addr[0], self._next_port) in table:
            self._next_port += 1
        self._next_port += 1
        return (addr[0], self._next_port - 1)

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel:
        addr = self._port(local, self._udp)
        ch = _MemoryDatagram(self, addr)
        self._udp[addr] = ch
        return ch

    async def connect(self, remote: Addr) -> ByteStream:
        server = self._tcp.get(remote)
        if server is None:
            raise NetError(f"cannot connect to {remote[0]}:{remote[1]}: connection refused")
        local = self._port((LOOPBACK, 0), self._tcp)
        client, served = _MemoryStream(remote), _MemoryStream(local)
        client.other, served.other = served, client

        async def run() -> None:
            try:
                await server.handler(served)
            finally:
                served.close()

        task = asyncio.get_running_loop().create_task(run(), name=f"tcp-{remote[1]}")
        server.tasks.add(task)
        task.add_done_callback(server.tasks.discard)
        return client

    async def serve(self, local: Addr, handler: StreamHandler) -> Server:
        addr = self._port(local, self._tcp)
        s = _MemoryServer(self, addr, handler)
        self._tcp[addr] = s
        return s


# -- tapping (the flight log) -------------------------------------------------------------------
PacketTap = Callable[[str, bytes, Addr], None]
"""``tap(direction, data, peer)``: direction "rx" or "tx"; called for every datagram or stream
chunk crossing a tapped network, at the moment it crosses."""


class _TapDatagram(DatagramChannel):
    def __init__(self, inner: DatagramChannel, tap: PacketTap) -> None:
        super().__init__()
        self._inner, self._tap = inner, tap

    @property
    def local_addr(self) -> Addr:
        return self._inner.local_addr

    def send(self, data: bytes, addr: Addr) -> None:
        self._tap("tx", data, addr)
        self._inner.send(data, addr)

    async def recv(self) -> tuple[bytes, Addr]:
        data, addr = await self._inner.recv()
        self._tap("rx", data, addr)
        return data, addr

    def recv_nowait(self) -> tuple[bytes, Addr] | None:
        got = self._inner.recv_nowait()
        if got is not None:
            self._tap("rx", got[0], got[1])
        return got

    async def each(self, handle: DatagramHandler) -> NoReturn:
        tap = self._tap

        def tapped(data: bytes, addr: Addr) -> None:
            tap("rx", data, addr)
            handle(data, addr)

        await self._inner.each(tapped)

    @property
    def queued(self) -> int:
        return self._inner.queued

    def join_multicast(self, group: str, iface: str = "0.0.0.0") -> bool:
        return self._inner.join_multicast(group, iface)

    @property
    def inner(self) -> DatagramChannel:
        """The tapped channel (its ``dropped`` counts overflowed datagrams)."""
        return self._inner

    def close(self) -> None:
        self.closed = True
        self._inner.close()


class _TapStream(ByteStream):
    def __init__(self, inner: ByteStream, tap: PacketTap) -> None:
        self._inner, self._tap = inner, tap

    async def read(self, max_bytes: int = 65536) -> bytes:
        data = await self._inner.read(max_bytes)
        if data:
            self._tap("rx", data, self._inner.peer_addr)
        return data

    def write(self, data: bytes) -> None:
        self._tap("tx", data, self._inner.peer_addr)
        self._inner.write(data)

    def close(self) -> None:
        self._inner.close()

    @property
    def peer_addr(self) -> Addr:
        return self._inner.peer_addr


class TapNetwork(Network):
    """Wraps a network so every byte an adapter sends or receives is also handed to ``tap``
    (the flight log records the raw traffic this way, without the adapters knowing)."""

    def __init__(self, inner: Network, tap: PacketTap) -> None:
        self.inner, self.tap = inner, tap

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel:
        return _TapDatagram(await self.inner.datagram(local, reuse_port=reuse_port), self.tap)

    async def connect(self, remote: Addr) -> ByteStream:
        return _TapStream(await self.inner.connect(remote), self.tap)

    async def serve(self, local: Addr, handler: StreamHandler) -> Server:
        return await self.inner.serve(local, lambda s: handler(_TapStream(s, self.tap)))

    def hold(self) -> None:
        self.inner.hold()

    def release(self) -> None:
        self.inner.release()

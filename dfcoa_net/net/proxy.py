"""``LinkProxy``: a user-space TCP proxy that injects real network faults into one process's link.

docs/design.md section 8: the ``delay`` (mean +- jitter) and ``partition`` faults act on the
network, not on the process, and ``tc netem`` is not available on the machines this runs on. So the
supervisor starts one ``LinkProxy`` between the faulted process and its router: the process
connects to ``proxy.endpoint`` instead of the router's endpoint, the proxy forwards every
connection to the router, and all of that process's Zenoh traffic passes through it. The
supervisor changes the fault at run time from its own thread; the proxy runs an asyncio loop
in a daemon thread and every control call is executed on that loop (so there are no locks and
no shared mutable state between threads).

What it owns: the listening socket on 127.0.0.1, both sockets of every proxied connection, the
per-direction delay queues and the counters returned by ``stats()``. ``close()`` releases all
of them and joins the thread.

Fault model (per connection, each direction independently):

* delay: a chunk read at loop time ``t`` is released at ``max(previous release, t + sample)``
  with ``sample = max(0, mean_ms + U(-jitter_ms, +jitter_ms))`` (uniform, clipped at zero, so
  with ``jitter_ms > mean_ms`` the effective mean is above ``mean_ms``). The ``max`` keeps the
  byte order of the stream: a late sample delays the chunks behind it rather than reordering
  them. EOF (half-close) travels through the same queue, so it is delayed like the data.
  asyncio's timers wake up to ~1 ms late (epoll counts milliseconds): delay 100 is ~101 ms.
* blackhole (partition): bytes read from either side are counted and discarded, bytes still
  queued when they come due are discarded too (in flight on a cut link), and an EOF read during
  the blackhole is lost. A connection accepted during the blackhole is held without connecting
  upstream (a partitioned link cannot open connections). When the blackhole ends, every
  connection that lost anything is reset (RST to both sides): its byte stream is corrupt, so the
  only honest thing is to make both ends notice and reconnect. Idle connections survive.
* reset: every current connection is closed with RST to both sides.
* upstream refusing (or not answering within ``connect_timeout_s``): the client connection is
  reset, which is what the client would have seen connecting directly.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import math
import random
import socket
import struct
import threading
from collections.abc import Callable
from typing import Any

_EOF = None  # the queue item that stands for a half-close


def _sockopt(writer: asyncio.StreamWriter, level: int, opt: int, value: int | bytes) -> None:
    sock = writer.get_extra_info("socket")
    try:
        if sock is not None:
            sock.setsockopt(level, opt, value)
    except OSError:  # the peer is already gone: nothing to tune
        pass


def _rst(writer: asyncio.StreamWriter | None) -> None:
    """Close with RST (SO_LINGER 0): the peer sees ECONNRESET at once instead of a clean FIN,
    and no socket lingers in TIME_WAIT or with unsent data."""
    if writer is not None and not writer.transport.is_closing():
        _sockopt(writer, socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        writer.transport.abort()


def _nodelay(writer: asyncio.StreamWriter) -> None:
    # Nagle + delayed ACK would add tens of ms to small Zenoh frames: the proxy must add nothing
    _sockopt(writer, socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class _Direction:
    """One direction of one connection: a queue of (release time, chunk or EOF)."""

    def __init__(self, name: str):
        self.name = name  # "up" (client -> upstream) or "down" (upstream -> client)
        self.items: collections.deque[tuple[float, bytes | None]] = collections.deque()
        self.buffered = 0  # bytes queued, bounded by the proxy's max_buffer_bytes
        self.last_release = 0.0
        self.has_items = asyncio.Event()
        self.has_room = asyncio.Event()
        self.has_room.set()


class _Conn:
    def __init__(self, client_w: asyncio.StreamWriter):
        self.client_w = client_w
        self.upstream_w: asyncio.StreamWriter | None = None
        self.tainted = False  # lost bytes or an EOF to the blackhole: its stream is corrupt
        self.pumps: list[asyncio.Task] = []  # the upstream connect, then read/write each way
        self.closed = False

    def abort(self) -> None:
        if self.closed:
            return
        self.closed = True
        _rst(self.client_w)
        _rst(self.upstream_w)
        for t in self.pumps:
            if t is not asyncio.current_task():
                t.cancel()


class LinkProxy:
    """A TCP proxy from ``127.0.0.1:listen_port`` to ``upstream_host:upstream_port`` with
    run-time delay, jitter, blackhole and reset (see the module docstring for the model).

    ``seed`` seeds the jitter samples; ``max_buffer_bytes`` bounds the bytes queued per
    direction of a connection (the reader waits when it is full, so a delayed fast sender is
    throttled instead of growing memory); ``connect_timeout_s`` bounds the upstream connect;
    ``control_timeout_s`` bounds how long a control call waits for the proxy's loop.
    All methods are safe to call from any thread.
    """

    def __init__(self, upstream_host: str, upstream_port: int, listen_port: int = 0,
                 seed: int = 0, *, max_buffer_bytes: int = 16 << 20, read_size: int = 64 << 10,
                 connect_timeout_s: float = 5.0, control_timeout_s: float = 5.0):
        if max_buffer_bytes < read_size or read_size < 1:
            raise ValueError("need 1 <= read_size <= max_buffer_bytes")
        self.upstream_host = upstream_host
        self.upstream_port = upstream_port
        self.listen_port = listen_port
        self.max_buffer_bytes = max_buffer_bytes
        self.read_size = read_size
        self.connect_timeout_s = connect_timeout_s
        self.control_timeout_s = control_timeout_s
        self._rng = random.Random(seed)
        self._delay_s, self._jitter_s, self._blackhole = 0.0, 0.0, False
        self._conns: set[_Conn] = set()  # open connections
        self._handlers: set[asyncio.Task] = set()  # one per accepted connection, until it ends
        self._stats = dict(accepted=0, open=0, bytes_up=0, bytes_down=0, bytes_dropped=0,
                           resets=0, upstream_failures=0)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stop: asyncio.Event | None = None  # set on the loop by close()
        self._port: int | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self, timeout_s: float = 10.0) -> int:
        """Bind, start the loop thread, and return the listening port on 127.0.0.1."""
        if self._thread is not None:
            raise RuntimeError("LinkProxy already started")
        ready: concurrent.futures.Future[int] = concurrent.futures.Future()
        self._thread = threading.Thread(target=self._run, args=(ready,), daemon=True,
                                        name=f"link-proxy->{self.upstream_port}")
        self._thread.start()
        try:
            self._port = ready.result(timeout_s)
        except BaseException:
            self.close()
            raise
        return self._port

    @property
    def port(self) -> int:
        if self._port is None:
            raise RuntimeError("LinkProxy not started")
        return self._port

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint the faulted process connects to instead of its router's."""
        return f"tcp/127.0.0.1:{self.port}"

    def close(self, timeout_s: float = 5.0) -> bool:
        """Stop listening, reset every connection, stop the loop and join its thread; False if
        the thread did not end within ``timeout_s`` (it is a daemon, so it cannot block exit)."""
        th = self._thread
        if th is None:
            return True
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(stop.set)
            except RuntimeError:  # the loop closed meanwhile
                pass
        th.join(timeout_s)
        return not th.is_alive()

    def __enter__(self) -> LinkProxy:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ control
    def set_delay(self, mean_ms: float, jitter_ms: float = 0.0) -> None:
        """One-way latency added to each direction: mean +- uniform jitter, clipped at 0."""
        if not (0 <= mean_ms < math.inf and 0 <= jitter_ms < math.inf):
            raise ValueError(f"delay {mean_ms} +- {jitter_ms} ms: need finite values >= 0")

        def apply() -> None:
            self._delay_s, self._jitter_s = mean_ms / 1000.0, jitter_ms / 1000.0

        self._call(apply)

    def set_blackhole(self, on: bool) -> None:
        """Partition the link (on) or heal it (off); healing resets every connection that lost
        bytes, so both ends reconnect. Returns once the resets are done."""

        def apply() -> None:
            was, self._blackhole = self._blackhole, bool(on)
            if was and not on:
                for c in [c for c in self._conns if c.tainted]:
                    self._reset(c)

        self._call(apply)

    def reset(self) -> None:
        """Reset (RST) every current connection, both sides; returns once they are closed."""
        self._call(lambda: [self._reset(c) for c in list(self._conns)])

    def stats(self) -> dict[str, Any]:
        """Counters: connections ``accepted`` and ``open``, ``bytes_up`` (client -> upstream)
        and ``bytes_down`` forwarded, ``bytes_dropped`` by the blackhole, ``resets`` done by the
        proxy, ``upstream_failures`` (connects refused or timed out), and the current settings
        ``delay_ms``, ``jitter_ms``, ``blackhole``."""
        return self._call(lambda: dict(self._stats, delay_ms=self._delay_s * 1000.0,
                                       jitter_ms=self._jitter_s * 1000.0,
                                       blackhole=self._blackhole))

    def _call(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn`` on the proxy's loop and wait for it (directly before start / after close,
        when no loop thread touches the state)."""
        loop = self._loop
        if loop is None or not loop.is_running() or self._thread is threading.current_thread():
            return fn()
        fut: concurrent.futures.Future = concurrent.futures.Future()

        def run() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
                fut.set_exception(exc)

        try:
            loop.call_soon_threadsafe(run)
        except RuntimeError:  # the loop closed meanwhile: no thread touches the state now
            return fn()
        return fut.result(self.control_timeout_s)

    # ------------------------------------------------------------------ the loop thread
    def _run(self, ready: concurrent.futures.Future) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._main(ready))
        except BaseException as exc:  # noqa: BLE001 - a bind failure goes to start()
            if not ready.done():
                ready.set_exception(exc)
        finally:
            loop.close()

    async def _main(self, ready: concurrent.futures.Future) -> None:
        self._stop = asyncio.Event()
        server = await asyncio.start_server(self._on_client, "127.0.0.1", self.listen_port)
        try:
            ready.set_result(server.sockets[0].getsockname()[1])
            await self._stop.wait()
        finally:
            server.close()
            # handlers are never cancelled (Python 3.11's streams callback logs a cancelled
            # one): aborting a connection ends its handler promptly, so abort and wait until
            # none is left, including one accepted just before the listener closed
            await asyncio.sleep(0)
            while self._handlers:
                for c in list(self._conns):
                    c.abort()
                await asyncio.wait(list(self._handlers))
            await server.wait_closed()

    def _reset(self, conn: _Conn) -> None:
        if not conn.closed:
            self._stats["resets"] += 1
            conn.abort()
            self._forget(conn)

    def _forget(self, conn: _Conn) -> None:
        if conn in self._conns:
            self._conns.remove(conn)
            self._stats["open"] -= 1

    async def _on_client(self, client_r: asyncio.StreamReader,
                         client_w: asyncio.StreamWriter) -> None:
        me = asyncio.current_task()
        self._handlers.add(me)
        conn = _Conn(client_w)
        self._conns.add(conn)
        self._stats["accepted"] += 1
        self._stats["open"] += 1
        _nodelay(client_w)
        try:
            await self._serve(conn, client_r, client_w)
        except OSError:
            pass  # a peer reset the connection: the finally resets the other side
        finally:
            conn.abort()  # no-op after a clean close; otherwise RST to both, no socket leaks
            if conn.pumps:
                await asyncio.wait(conn.pumps)
                for t in conn.pumps:  # retrieve every error, or asyncio logs it at GC
                    if not t.cancelled():
                        t.exception()
            self._forget(conn)
            self._handlers.discard(me)

    async def _serve(self, conn: _Conn, client_r: asyncio.StreamReader,
                     client_w: asyncio.StreamWriter) -> None:
        if self._blackhole:
            # a partitioned link cannot open connections: hold the client, drop its bytes;
            # healing resets it (tainted), and the client connects again
            conn.tainted = True
            while data := await client_r.read(self.read_size):
                self._stats["bytes_dropped"] += len(data)
            return
        # a task of its own so that abort() can cancel it without cancelling the handler
        connecting = asyncio.create_task(asyncio.wait_for(
            asyncio.open_connection(self.upstream_host, self.upstream_port),
            self.connect_timeout_s))
        conn.pumps = [connecting]
        await asyncio.wait(conn.pumps)
        if connecting.cancelled():
            return  # reset or closed while connecting
        if connecting.exception() is not None:
            self._stats["upstream_failures"] += 1
            return  # refused or timed out: the handler resets the client
        up_r, up_w = connecting.result()
        conn.upstream_w = up_w
        _nodelay(up_w)
        if conn.closed:
            _rst(up_w)
            return
        up, down = _Direction("up"), _Direction("down")
        conn.pumps = [asyncio.create_task(self._read(conn, client_r, up)),
                      asyncio.create_task(self._write(conn, up_w, up)),
                      asyncio.create_task(self._read(conn, up_r, down)),
                      asyncio.create_task(self._write(conn, client_w, down))]
        # all four end normally once both EOFs are delivered; an error (a peer's RST) in any
        # resets both sides (the handler); a reset by the proxy cancels them all
        await asyncio.wait(conn.pumps, return_when=asyncio.FIRST_EXCEPTION)
        failed = any(t.done() and not t.cancelled() and t.exception() is not None
                     for t in conn.pumps)
        if not failed and not conn.closed:
            conn.closed = True
            client_w.close()
            up_w.close()

    async def _read(self, conn: _Conn, reader: asyncio.StreamReader, d: _Direction) -> None:
        loop = asyncio.get_running_loop()
        while True:
            data = await reader.read(self.read_size)
            now = loop.time()  # t of the model: when the chunk was read
            if self._blackhole:
                conn.tainted = True
                if not data:
                    return  # the FIN is lost on the cut link; healing resets the conn
                self._stats["bytes_dropped"] += len(data)
                continue
            while d.buffered >= self.max_buffer_bytes:
                d.has_room.clear()
                await d.has_room.wait()
            sample = 0.0
            if self._delay_s > 0 or self._jitter_s > 0:
                sample = max(0.0, self._delay_s + self._rng.uniform(-self._jitter_s,
                                                                    self._jitter_s))
            d.last_release = max(d.last_release, now + sample)
            d.items.append((d.last_release, data or _EOF))
            d.buffered += len(data)
            d.has_items.set()
            if not data:
                return

    async def _write(self, conn: _Conn, writer: asyncio.StreamWriter, d: _Direction) -> None:
        loop = asyncio.get_running_loop()
        count = "bytes_up" if d.name == "up" else "bytes_down"
        while True:
            while not d.items:
                d.has_items.clear()
                await d.has_items.wait()
            release, data = d.items[0]
            wait_s = release - loop.time()
            if wait_s > 0:
                await asyncio.sleep(wait_s)
            d.items.popleft()
            if data is not _EOF:
                d.buffered -= len(data)
                d.has_room.set()
            if self._blackhole:  # came due while the link is cut: lost in flight
                conn.tainted = True
                if data is _EOF:
                    # the FIN is lost: park (not end) so the conn is not closed cleanly
                    # through the partition; the heal resets it
                    await loop.create_future()
                self._stats["bytes_dropped"] += len(data)
                continue
            if data is _EOF:
                if writer.can_write_eof():
                    writer.write_eof()
                return
            writer.write(data)
            await writer.drain()
            self._stats[count] += len(data)

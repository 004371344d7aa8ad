"""LinkProxy with plain sockets on 127.0.0.1: forwarding, delay, order under jitter, blackhole,
reset, a refusing upstream, half-close and clean shutdown."""

from __future__ import annotations

import os
import socket
import struct
import threading
import time

import pytest
from netutil import free_port, wait_for

from dfcoa_net.net.proxy import LinkProxy

EOF_MARK = b"<eof>"


class EchoServer:
    """Echoes every connection; on the client's EOF it sends ``EOF_MARK`` and closes, so a test
    sees that the half-close reached the server and that the server's FIN came back."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.conns: set[socket.socket] = set()
        self.lock = threading.Lock()
        self.threads: list[threading.Thread] = []
        self.accepter = threading.Thread(target=self._accept, daemon=True)
        self.accepter.start()

    def _accept(self) -> None:
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self.lock:
                self.conns.add(c)
            t = threading.Thread(target=self._echo, args=(c,), daemon=True)
            self.threads.append(t)
            t.start()

    def _echo(self, c: socket.socket) -> None:
        try:
            while data := c.recv(65536):
                c.sendall(data)
            c.sendall(EOF_MARK)
        except OSError:
            pass
        finally:
            with self.lock:
                self.conns.discard(c)
            c.close()

    def open_conns(self) -> int:
        with self.lock:
            return len(self.conns)

    def close(self) -> None:
        self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()
        with self.lock:
            for c in self.conns:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:  # already reset by the peer
                    pass
        self.accepter.join(5)
        for t in self.threads:
            t.join(5)


@pytest.fixture
def echo():
    s = EchoServer()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def proxy(echo):
    p = LinkProxy("127.0.0.1", echo.port, seed=1)
    p.start()
    try:
        yield p
    finally:
        assert p.close()


def connect(port: int, timeout_s: float = 5.0) -> socket.socket:
    c = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return c


def recv_exact(c: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = c.recv(n - len(buf))
        if not chunk:
            raise EOFError(f"closed after {len(buf)} of {n} bytes")
        buf += chunk
    return buf


def closed_by_peer(c: socket.socket) -> bool:
    """True when the peer closed or reset this socket (EOF or ECONNRESET), after any data."""
    try:
        while c.recv(65536):
            pass
        return True
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def test_forwards_both_ways_with_no_delay_and_propagates_half_close(proxy, echo):
    assert proxy.endpoint == f"tcp/127.0.0.1:{proxy.port}"
    with connect(proxy.port) as c:
        for k in range(50):
            msg = f"hello {k}".encode()
            c.sendall(msg)
            assert recv_exact(c, len(msg)) == msg
        # half-close: our FIN reaches the server, which still answers, then its FIN comes back
        c.shutdown(socket.SHUT_WR)
        assert recv_exact(c, len(EOF_MARK)) == EOF_MARK
        assert c.recv(10) == b""
    sent = sum(len(f"hello {k}") for k in range(50))
    st = proxy.stats()
    assert st["accepted"] == 1
    assert st["bytes_up"] == sent
    assert st["bytes_down"] == sent + len(EOF_MARK)
    assert st["bytes_dropped"] == 0 and st["resets"] == 0
    assert wait_for(lambda: proxy.stats()["open"] == 0)


def test_delay_is_added_to_each_direction(proxy):
    proxy.set_delay(100)
    assert proxy.stats()["delay_ms"] == 100
    with connect(proxy.port) as c:
        c.sendall(b"x")  # the first round trip also pays the connection set-up
        recv_exact(c, 1)
        t0 = time.monotonic()
        c.sendall(b"ping")
        assert recv_exact(c, 4) == b"ping"
        assert time.monotonic() - t0 >= 2 * 0.100 - 0.005
        proxy.set_delay(0)
        c.sendall(b"pong")
        assert recv_exact(c, 4) == b"pong"


def test_jitter_keeps_the_byte_order_of_1000_messages(proxy):
    proxy.set_delay(10, jitter_ms=10)  # samples in [0, 20] ms: unordered release would reorder
    n = 1000
    with connect(proxy.port, timeout_s=30) as c:

        def send() -> None:
            for k in range(n):
                c.sendall(struct.pack("!I", k))
                if k % 4 == 0:
                    time.sleep(0.0005)  # spread the messages over many chunks of the proxy

        th = threading.Thread(target=send)
        th.start()
        data = recv_exact(c, 4 * n)
        th.join(10)
    assert list(struct.unpack(f"!{n}I", data)) == list(range(n))


def test_bulk_transfer_through_a_small_buffer_is_intact(echo):
    # the reader waits when a direction's buffer is full: nothing is lost or reordered
    with LinkProxy("127.0.0.1", echo.port, max_buffer_bytes=32 << 10,
                   read_size=8 << 10) as p, connect(p.port, timeout_s=30) as c:
        p.set_delay(1)
        payload = os.urandom(2 << 20)
        th = threading.Thread(target=c.sendall, args=(payload,))
        th.start()
        assert recv_exact(c, len(payload)) == payload
        th.join(10)
        assert p.stats()["bytes_up"] == len(payload)


def test_blackhole_drops_and_counts_then_resets_the_damaged_connections(proxy, echo):
    with connect(proxy.port) as hit, connect(proxy.port) as idle:
        for c in (hit, idle):
            c.sendall(b"ok")
            assert recv_exact(c, 2) == b"ok"
        proxy.set_blackhole(True)
        hit.sendall(b"lost" * 10)
        assert wait_for(lambda: proxy.stats()["bytes_dropped"] == 40)
        late = connect(proxy.port)  # opened during the partition: held, never reaches upstream
        late.sendall(b"late")
        assert wait_for(lambda: proxy.stats()["bytes_dropped"] == 44)
        hit.settimeout(0.3)
        with pytest.raises(TimeoutError):  # nothing comes back through a cut link
            hit.recv(10)
        assert echo.open_conns() == 2
        proxy.set_blackhole(False)
        st = proxy.stats()
        assert st["resets"] == 2 and st["open"] == 1 and not st["blackhole"]
        hit.settimeout(5)
        late.settimeout(5)
        assert closed_by_peer(hit) and closed_by_peer(late)
        late.close()
        assert wait_for(lambda: echo.open_conns() == 1)  # the upstream side went too
        # the idle connection lost nothing, so it survives the partition
        idle.sendall(b"still")
        assert recv_exact(idle, 5) == b"still"
    with connect(proxy.port) as again:
        again.sendall(b"new")
        assert recv_exact(again, 3) == b"new"


def test_reset_closes_every_connection_and_new_ones_work(proxy, echo):
    a, b = connect(proxy.port), connect(proxy.port)
    with a, b:
        for c in (a, b):
            c.sendall(b"hi")
            assert recv_exact(c, 2) == b"hi"
        proxy.reset()
        assert proxy.stats()["resets"] == 2 and proxy.stats()["open"] == 0
        assert closed_by_peer(a) and closed_by_peer(b)
        assert wait_for(lambda: echo.open_conns() == 0)
    with connect(proxy.port) as c:
        c.sendall(b"again")
        assert recv_exact(c, 5) == b"again"
    assert proxy.stats()["accepted"] == 3


def test_a_refusing_upstream_closes_the_client():
    with LinkProxy("127.0.0.1", free_port()) as p:
        try:
            with connect(p.port) as c:
                assert closed_by_peer(c)
        except ConnectionResetError:
            pass  # the reset can beat connect() itself back to the client: closed just the same
        assert wait_for(lambda: p.stats()["upstream_failures"] == 1)
        assert p.stats()["open"] == 0


def test_bad_delay_is_refused(proxy):
    for bad in ((-1, 0), (1, -1), (float("nan"), 0), (float("inf"), 0)):
        with pytest.raises(ValueError):
            proxy.set_delay(*bad)


def _fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def test_close_leaves_no_thread_and_no_socket(echo):
    before_fds = _fds()
    p = LinkProxy("127.0.0.1", echo.port)
    port = p.start()
    p.set_delay(50, 10)
    c = connect(port)
    c.sendall(b"x")
    assert recv_exact(c, 1) == b"x"
    c.sendall(b"queued")  # still in the delay queue when the proxy closes
    assert p.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("link-proxy")]
    assert closed_by_peer(c)
    c.close()
    assert wait_for(lambda: echo.open_conns() == 0)
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5).close()
    assert wait_for(lambda: _fds() == before_fds)
    assert p.close()  # twice is fine

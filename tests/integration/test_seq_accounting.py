"""Message accounting over real Zenoh: a publisher that loses a message is caught by its
receiver, reported in the receiver's own telemetry, and fails the soak's loss criterion."""

from __future__ import annotations

import threading

from netutil import wait_for

from dfcoa_net.config import NetworkConfig, SoakConfig
from dfcoa_net.net import keys, messages
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.net.session import FleetSession, StampedPublisher
from dfcoa_net.soak.summary import message_losses
from dfcoa_net.soak.verdict import loss_criterion


class LosingPublisher(StampedPublisher):
    """A test double of a publisher whose ``lose``-th message never leaves (its number is
    used up, as a message lost on the way would be)."""

    def __init__(self, inner: StampedPublisher, lose: int):
        self.__dict__.update(inner.__dict__)
        self._n, self._lose = 0, lose

    def put(self, payload: bytes) -> None:
        self._n += 1
        if self._n == self._lose:
            next(self._seq)
            return
        super().put(payload)


def test_a_lost_message_is_counted_per_topic_and_publisher_and_fails_the_soak(router):
    fleet = "seqs1"
    net = NetworkConfig(connect=[router.endpoint], fleet=fleet, telemetry_interval_s=0.5)
    got: list[bytes] = []
    reports: list = []
    lock = threading.Lock()

    def on_report(_key, payload):
        with lock:
            reports.append(messages.decode("seqs", payload))

    with FleetSession(net, name="listener") as listener, \
            ProcessShell("recorder", 0, net, signals=False) as rx, \
            FleetSession(net, name="agent1") as tx:
        listener.subscribe(keys.all_telemetry(fleet, "seqs"), on_report)
        rx.subscribe_raw(keys.cmd(fleet, 1), lambda _k, p: got.append(p))
        pub = tx.publisher(keys.cmd(fleet, 1))
        assert wait_for(lambda: (pub.put(b"hello"), len(got) > 0)[1])
        losing = LosingPublisher(pub, lose=3)
        for i in range(10):
            losing.put(f"m{i}".encode())
        wanted = {f"m{i}".encode() for i in range(10) if i != 2}
        assert wait_for(lambda: wanted <= set(got))
        assert b"m2" not in got

        def counted():
            with lock:
                rows = [r for m in reports for r in m.rows if r[0] == "ugv-1-cmd"]
            return rows

        assert wait_for(lambda: sum(r[3] for r in counted()) >= len(got))
    rows = counted()
    assert {r[1] for r in rows} == {tx.publisher_name}  # per publisher incarnation
    assert all(r[2] for r in rows)  # a reliable topic
    received, gaps, dups, reordered = (sum(r[i] for r in rows) for i in (3, 4, 5, 6))
    assert (received, gaps, dups, reordered) == (len(got), 1, 0, 0)
    # the same rows as the recorder writes them to messages.csv, judged by the soak
    csv_rows = [{"start_s": m.start_s, "end_s": m.end_s, "topic": r[0], "publisher": r[1],
                 "reliable": r[2], "received": r[3], "gaps": r[4], "duplicates": r[5],
                 "reordered": r[6]} for m in reports for r in m.rows]
    t = message_losses(csv_rows, windows=[])["totals"]
    crit = loss_criterion(t["reliable_lost_outside"], t.get("reliable_lost_inside", 0),
                          SoakConfig())
    assert crit.ok is False and crit.value == 1

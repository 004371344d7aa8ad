"""One mission for the whole fleet (docs/design.md section 1, "Readiness by protocol"): the
world announces the digest of what it runs (``fleet.Setup.digest``: the resolved scenario and
the map's cells) on ``keys.scenario`` all run, every ``ANNOUNCE_S``; every other process compares it
with its own and leaves a different mission (exit ``EXIT_MISMATCH``, the reason in its log,
which its supervisor shows), withdrawing its token as soon as it has heard. The world starts
tick 0 only after every token has been there for ``SETTLE_S`` more, the time such a process
takes to hear the digest and withdraw. Measured
before: two hosts started from different scenario files ran to exit 0, with 19 m of
localisation error.
"""

from __future__ import annotations

import threading

from dfcoa_net.net import keys, messages
from dfcoa_net.state import ScenarioDigest

# a process's exit status when it refused to join another mission
EXIT_MISMATCH = 5
# the world announces every ANNOUNCE_S and starts tick 0 once every token has stayed SETTLE_S:
# a process of another mission hears the digest within ANNOUNCE_S of subscribing and withdraws
# its token at once: measured 6-54 ms from token to withdrawal over 12 refused agents, the world
# first; none lived to the world's own token, the agents first. 1 s at 2 Hz cost 0.6 s a start
ANNOUNCE_S = 0.1
SETTLE_S = 0.3


def announce(sh, digest: str, every_s: float = ANNOUNCE_S) -> threading.Thread:
    """The world's side: publish ``digest`` now and every ``every_s`` until the shell stops
    or its session closes (a thread)."""
    pub = sh.publisher(keys.scenario(sh.fleet), reliable_block=False)
    payload = messages.encode(ScenarioDigest(digest))

    def loop() -> None:
        while True:
            try:
                pub.put(payload)
            except Exception:  # noqa: BLE001 - zenoh's ZError: the session has closed
                return
            if sh.stop.wait(every_s):
                return

    t = threading.Thread(target=loop, name="mission-announce", daemon=True)
    t.start()
    return t


def watch(sh, digest: str, what: str) -> threading.Event:
    """Every other process: compare the world's digest with ``digest`` when it arrives (the
    world may start later, on another host: the process declares itself ready meanwhile, so
    its token keeps meaning "subscribed"). On a mismatch the returned event is set, the
    reason logged as an error and the shell stopped; the process then exits with
    ``EXIT_MISMATCH``. ``what`` names this process's scenario in the message."""
    refused = threading.Event()
    heard = threading.Event()
    sub: list = []
    declared = threading.Event()

    def forget() -> None:
        # heard once, the subscription goes (from a thread of its own: not inside its own
        # callback), so that an agent's session keeps only its two data subscriptions, the
        # decentralisation invariant (docs/design.md section 1)
        if declared.wait(5.0):
            try:
                sub[0].undeclare()
            except Exception:  # noqa: BLE001 - the session is closing: it goes with it
                pass

    def on(_key: str, msg: ScenarioDigest) -> None:
        if heard.is_set():
            return
        heard.set()
        threading.Thread(target=forget, name="mission-heard", daemon=True).start()
        if msg.digest != digest:
            # the token goes at once, not when the session closes: counted by nobody
            threading.Thread(target=sh.withdraw, name="mission-refused", daemon=True).start()
            sh.log.error("%s is not the mission the world runs (scenario digest %s, the "
                         "world's %s): start every host from the same scenario file and "
                         "options", what, digest, msg.digest)
            refused.set()
            sh.stop.set()

    sub.append(sh.subscribe("scenario", keys.scenario(sh.fleet), on))
    declared.set()
    return refused

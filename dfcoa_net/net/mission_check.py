"""One mission for the whole fleet (docs/design.md section 1, "Readiness by protocol"): the
world announces the digest of what it runs (``fleet.Setup.digest``: the resolved scenario and
the map's cells) on ``keys.scenario`` all run, twice a second; every other process compares
its own before it declares itself ready, and refuses to join a different mission (exit
``EXIT_MISMATCH``, the reason in its log, which its supervisor shows). Measured
before: two hosts started from different scenario files ran to exit 0, with 19 m of
localisation error.
"""

from __future__ import annotations

import threading

from dfcoa_net.net import keys, messages
from dfcoa_net.state import ScenarioDigest

# a process's exit status when it refused to join another mission
EXIT_MISMATCH = 5


def announce(sh, digest: str, every_s: float = 0.5) -> threading.Thread:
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


def joins(sh, digest: str, what: str) -> bool:
    """Every other process: wait for the world's digest (as long as the process runs: the
    world may start later, on another host); False, with the reason logged as an error, when
    it is not ``digest``. ``what`` names this process's scenario in the message."""
    seen: list[str] = [""]
    got = threading.Event()

    def on(_key: str, msg: ScenarioDigest) -> None:
        seen[0] = msg.digest
        got.set()

    sh.subscribe("scenario", keys.scenario(sh.fleet), on)
    while not got.wait(0.1):
        if sh.stop.is_set():
            return True  # stopped before the world spoke: nothing to refuse
    if seen[0] == digest:
        return True
    sh.log.error("%s is not the mission the world runs (scenario digest %s, the world's %s): "
                 "start every host from the same scenario file and options", what, digest,
                 seen[0])
    return False

"""Log lines of every dfcoa-net process: the stdlib ``logging`` module, one format.

Each line: UTC time (ISO 8601, milliseconds), level, the process's role and id, the message::

    2026-12-15T07:40:58.123Z INFO agent/3 resume: checkpoint of tick 200 at (3.10, 4.20)

or, with ``LogConfig.json_lines``, one JSON object per line with the same fields (``t``,
``level``, ``role``, ``id``, ``pid``, ``msg``). Logs go to standard error; a command's own
output (tables, paths) goes to standard output. Log text is for people: no process learns
anything from another's log (readiness is a protocol: docs/design.md section 1).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time

from dfcoa_net.config import LogConfig


class _Formatter(logging.Formatter):
    def __init__(self, role: str, ident: str, json_lines: bool):
        super().__init__()
        self._role, self._ident, self._json = role, ident, json_lines

    def format(self, record: logging.LogRecord) -> str:
        t = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
        t += f".{int(record.msecs):03d}Z"
        msg = record.getMessage()
        if record.exc_info:
            msg += "\n" + self.formatException(record.exc_info)
        if self._json:
            return json.dumps({"t": t, "level": record.levelname, "role": self._role,
                               "id": self._ident, "pid": os.getpid(), "msg": msg})
        return f"{t} {record.levelname} {self._role}/{self._ident} {msg}"


def setup_logging(cfg: LogConfig, role: str, ident: str | int = "0") -> logging.Logger:
    """Send every ``dfcoa`` logger's lines to standard error in the one format, as this
    process's ``role``/``ident``; returns the process's logger (``dfcoa.<role>``)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter(role, str(ident), cfg.json_lines))
    root = logging.getLogger("dfcoa")
    root.handlers[:] = [handler]
    root.setLevel(cfg.level.upper())
    root.propagate = False
    return logging.getLogger(f"dfcoa.{role}")

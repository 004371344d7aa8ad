"""dfcoa-net: DFCOA formation control over Zenoh.

The Python API (``dfcoa_net.api``): ``load_scenario``, ``simulate``, ``up`` and their
``RunResult``; the command line is ``dfcoa-net``.
"""

__version__ = "0.1.0"

_API = ("RunResult", "load_scenario", "simulate", "up")


def __getattr__(name: str):
    # the API on first use: ``import dfcoa_net`` stays as light as the processes need it
    if name in _API:
        from dfcoa_net import api

        return getattr(api, name)
    raise AttributeError(f"module 'dfcoa_net' has no attribute {name!r}")


__all__ = ["__version__", *_API]

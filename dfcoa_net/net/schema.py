"""How a wire message declares itself (docs/design.md section 2): one spec per dataclass field.

A message is a frozen dataclass decorated with ``@message(kind)``; each field is declared with
``wire(spec)``, its wire type and value checks, once. ``dfcoa_net.net.messages`` encodes and
strictly decodes any such class from these specs, and ``dfcoa_net.rundir.mcap_log`` writes its
JSON schema from them. For example::

    @message("cmd")
    @dataclass(frozen=True)
    class Command:
        agent_id: int = wire(Int(1, "max_agents"))
        v_mps: float = wire(Float(mag="max_abs_rate"))
        compute_s: float = wire(Float(0), default=0.0)

A bound written as a string names a ``messages.Limits`` attribute, read when decoding (so one
receiver can accept what another rejects). Pure (the standard library only), so
``dfcoa_net.state`` can declare its messages without importing msgpack or Zenoh.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

MAX_INT = 2**63 - 1  # ticks and counters must fit an int64 wherever numpy meets them
TWO_PI = 2.0 * math.pi
INF = math.inf

Bound = float | int | str  # a number, or the name of a ``Limits`` attribute


class Invalid(ValueError):
    """A declared check failed; the codec reraises it as ``DecodeError(kind, reason, detail)``.
    ``reason`` is one of the codec's fixed categories (``value``, ``range``, ...)."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


# --------------------------------------------------------------------------- scalars
@dataclass(frozen=True)
class Int:
    """An int (never a bool) in ``[lo, hi]``."""

    lo: Bound = 0
    hi: Bound = MAX_INT


@dataclass(frozen=True)
class Float:
    """A finite float (an int is accepted) in ``[lo, hi]`` and, if ``mag``, ``|x| <= mag``."""

    lo: Bound = -INF
    hi: Bound = INF
    mag: Bound | None = None


@dataclass(frozen=True)
class Bool:
    """A bool (never an int)."""


@dataclass(frozen=True)
class Word:
    """A short name: 1 to 32 of ``[A-Za-z0-9_-]``."""

    pattern: str = r"^[A-Za-z0-9_-]{1,32}$"


@dataclass(frozen=True)
class Text:
    """Free text of at most ``max_len`` UTF-8 bytes; longer text is cut (at a character
    boundary) when encoding."""

    max_len: int = 200


@dataclass(frozen=True)
class OneOf:
    """One of a fixed set of strings (a ``Literal``)."""

    choices: tuple[str, ...]


@dataclass(frozen=True)
class Rows:
    """A list of at most ``max_len`` fixed-width rows, one scalar spec per column, e.g. the
    truth's ``(agent index, "map" | "robot")`` collisions; decoded as a list of tuples."""

    columns: tuple[Int | Float | Bool | Word | OneOf, ...]
    max_len: Bound


# --------------------------------------------------------------------------- arrays
@dataclass(frozen=True)
class Ref:
    """An array dimension equal to dimension ``axis`` of an earlier field's array."""

    field: str
    axis: int = 0


# a dimension: an exact int, an inclusive (lo, hi) range, a Limits name (0 to that limit),
# or a Ref to another field's dimension
Dim = int | tuple[Bound, Bound] | str | Ref


@dataclass(frozen=True)
class Finite:
    """All values finite with ``|x| <= bound ** power``."""

    bound: Bound
    power: int = 1


@dataclass(frozen=True)
class Poses:
    """``(..., 3)`` poses: finite ``|x|, |y| <= bound``, ``|theta| <= 2 pi``."""

    bound: Bound


@dataclass(frozen=True)
class Ranges:
    """LiDAR ranges (REP-117): ``+inf`` (no return) and ``nan`` (dropout) allowed, negative
    values and ``-inf`` not."""


@dataclass(frozen=True)
class NanOr:
    """Each value ``nan`` (none) or in ``[lo, hi]``."""

    lo: float
    hi: float


@dataclass(frozen=True)
class Array:
    """An ndarray sent as ``{"dtype", "shape", "data"}`` (raw bytes in ``dtype``, e.g. ``"<f8"``).

    ``values``: the check on its elements. ``none``: if set, a ``None`` field is sent as an array
    of this value (every dim must then be an int or a ``Ref``). A leading variable dim followed by
    exact ones (a list of points) is reshaped to ``(-1, ...)`` when encoding, so ``[]`` works."""

    dtype: str
    shape: tuple[Dim, ...]
    values: Finite | Poses | Ranges | NanOr | None = None
    none: float | None = None


Spec = Int | Float | Bool | Word | Text | OneOf | Rows | Array


# --------------------------------------------------------------------------- messages
def wire(spec: Spec, **field_kwargs) -> dataclasses.Field:
    """A dataclass field with its wire spec (``field_kwargs``: ``default`` and the like)."""
    return dataclasses.field(metadata={"wire": spec}, **field_kwargs)


@dataclass(frozen=True)
class Message:
    """A class's wire declaration (``cls.__wire__``): kind, fields in wire order, and the
    cross-field check run on the decoded object (raising ``Invalid``)."""

    kind: str
    fields: tuple[tuple[str, Spec], ...]
    check: Callable[[object], None] | None = None


def message(kind: str, *, order: tuple[str, ...] | None = None,
            check: Callable[[object], None] | None = None):
    """Class decorator (above ``@dataclass``): declares ``kind`` and collects the field specs.
    ``order``: the wire order of the fields when it differs from the dataclass's."""

    def declare(cls):
        specs = {f.name: f.metadata.get("wire") for f in dataclasses.fields(cls)}
        missing = [name for name, spec in specs.items() if spec is None]
        names = order or tuple(specs)
        if missing or sorted(names) != sorted(specs):
            raise TypeError(f"{cls.__name__}: undeclared {missing} or bad order {order}")
        for i, name in enumerate(names):  # a Ref must point back to an earlier array
            refs = [d for d in getattr(specs[name], "shape", ()) if isinstance(d, Ref)]
            if any(r.field not in names[:i] for r in refs):
                raise TypeError(f"{cls.__name__}.{name}: Ref to a later or unknown field")
        cls.__wire__ = Message(kind, tuple((name, specs[name]) for name in names), check)
        return cls

    return declare

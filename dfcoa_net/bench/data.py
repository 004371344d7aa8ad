"""Where ``dfcoa-net bench plan`` finds its MovingAI maps, and each map's scenario file.

The data is the first of these that is given (one that is given but does not exist is an
error, not a reason to look further):

1. ``--data PATH``: a folder, or one ``.map`` file;
2. the environment variable ``DFCOA_DATA``;
3. ``shared/data`` beside the repository (``<repo>/../shared/data``, or one level higher),
   where a checkout and CI lay the external data.

A folder is used as it is when it holds ``.map`` files, else its ``movingai/`` subfolder (so
both ``shared/data`` and ``shared/data/movingai`` work). A map's scenario file is the first of
``<map>.map.scen`` (MovingAI's own naming), ``<map>.scen`` and ``<map>-random-1.scen`` (the
MAPF set's, as in shared/data) that exists.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path


class DataError(ValueError):
    """No usable MovingAI data; the one-line message says what was looked for."""


def _repo() -> Path:
    return Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class DataLookup:
    """Where the data is looked for when ``--data`` is not given: ``env_var`` in
    ``environ``, then each folder of ``beside_repo`` that exists."""

    env_var: str = "DFCOA_DATA"
    environ: Mapping[str, str] = field(default_factory=lambda: os.environ)
    beside_repo: tuple[Path, ...] = field(default_factory=lambda: (
        _repo().parent / "shared" / "data", _repo().parent.parent / "shared" / "data"))


def scen_candidates(map_path: Path) -> tuple[Path, ...]:
    """The scenario file names of a map, in the order they are tried."""
    m = Path(map_path)
    return (m.with_name(m.name + ".scen"), m.with_suffix(".scen"),
            m.with_name(f"{m.stem}-random-1.scen"))


def find_scen(map_path: Path) -> Path | None:
    return next((p for p in scen_candidates(map_path) if p.is_file()), None)


def no_scen(map_path: Path) -> str:
    names = ", ".join(p.name for p in scen_candidates(map_path))
    return f"{map_path}: no scenario file (looked for {names})"


def _checked(p: Path, what: str) -> Path:
    if not p.exists():
        raise DataError(f"{what}{p}: no such file or directory")
    if p.is_file():
        if p.suffix != ".map":
            raise DataError(f"{what}{p}: not a MovingAI .map file or a folder")
        return p
    for folder in (p, p / "movingai"):
        if folder.is_dir() and any(folder.glob("*.map")):
            return folder
    raise DataError(f"{what}{p}: no .map files in it or in {p / 'movingai'}")


def resolve_data(data: str | Path | None = None, lookup: DataLookup | None = None) -> Path:
    """The MovingAI folder (or single ``.map`` file) to benchmark; ``DataError`` if none."""
    lookup = lookup or DataLookup()
    if data is not None:
        return _checked(Path(data), "--data ")
    env = lookup.environ.get(lookup.env_var)
    if env:
        return _checked(Path(env), f"{lookup.env_var}=")
    for cand in lookup.beside_repo:
        if cand.is_dir():
            return _checked(cand, "")
    beside = " or ".join(str(c) for c in lookup.beside_repo) or "no folder beside the repo"
    raise DataError(f"no MovingAI data: no --data, {lookup.env_var} not set, no {beside}; pass "
                    f"--data DIR (a folder of .map and .scen files, or one .map) or set "
                    f"{lookup.env_var}")


def movingai_maps(source: Path, note: Callable[[str], None] = lambda _msg: None
                  ) -> list[tuple[Path, Path]]:
    """(map, scenario file) pairs of ``source`` (a folder or one ``.map``). A map of a folder
    without a scenario file is skipped with a ``note``; ``DataError`` when none is left."""
    source = Path(source)
    if source.is_file():
        scen = find_scen(source)
        if scen is None:
            raise DataError(no_scen(source))
        return [(source, scen)]
    pairs = []
    for m in sorted(source.glob("*.map")):
        scen = find_scen(m)
        if scen is None:
            note(no_scen(m) + "; skipped")
        else:
            pairs.append((m, scen))
    if not pairs:
        raise DataError(f"{source}: no .map file with a scenario file (<map>.map.scen, "
                        "<map>.scen or <map>-random-1.scen)")
    return pairs

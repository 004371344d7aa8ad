"""Reading configuration files: scenario and experiment TOML, bundled or given by path.

The one place that turns a file into a validated model of ``dfcoa_net.config``; every error is a
``ConfigError`` that names the file, the field and the reason, one line per problem.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from pydantic import ValidationError

from dfcoa_net.config import ConfigError, ExperimentConfig, Scenario


def bundled_scenarios() -> dict[str, Path]:
    """The scenario files shipped in ``dfcoa_net.configs`` (the repository's ``configs/``)."""
    from importlib import resources

    root = Path(str(resources.files("dfcoa_net.configs")))
    return {p.stem: p for p in sorted(root.glob("*.toml"))}


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A bundled scenario name (``scenario1``) or a path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    found = bundled_scenarios()
    if str(name_or_path) in found:
        return found[str(name_or_path)]
    raise ConfigError(f"{name_or_path}: no such scenario file, and not a bundled scenario "
                      f"(bundled: {', '.join(found) or 'none'})")


def format_validation_error(source: str, err: ValidationError,
                            top: str | None = "(top level)") -> str:
    """One line per problem: ``SOURCE: FIELD: REASON`` (``top`` names a whole-model error;
    None: ``SOURCE: REASON``, for a reason that names its fields itself); pydantic's "Value
    error, " prefix is dropped: the reason is the message itself."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or top
        msg = str(e["msg"]).removeprefix("Value error, ")
        lines.append(f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}")
    return "\n".join(lines)


def _read_toml(p: Path) -> dict:
    """A TOML file's table; every way it can fail is one ``ConfigError`` line."""
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: file not found") from exc
    except IsADirectoryError as exc:
        raise ConfigError(f"{p}: is a directory, not a TOML file") from exc
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a text file (not UTF-8 at byte {exc.start})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from exc


def _merged(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: tables merge key by key, anything else (lists included)
    replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _scenario_table(p: Path, seen: tuple[Path, ...] = ()) -> dict:
    """A scenario file's table with its ``extends`` chain resolved: ``extends = "scenario1"``
    (a bundled name, or a path relative to the file) takes that scenario and changes only what
    this file sets. Its map path is made absolute, relative to the file that gave it."""
    raw = _read_toml(p)
    base_name = raw.pop("extends", None)
    if isinstance(raw.get("map"), dict) and isinstance(raw["map"].get("path"), str):
        raw["map"]["path"] = str((p.parent / raw["map"]["path"]).resolve())
    if base_name is None:
        return raw
    if not isinstance(base_name, str):
        raise ConfigError(f"{p}: extends: a scenario name or a path, got {base_name!r}")
    local = p.parent / base_name
    base = local if local.suffix == ".toml" and local.exists() else resolve_scenario(base_name)
    if base.resolve() in seen + (p.resolve(),):
        raise ConfigError(f"{p}: extends: {base_name} extends this file again (a cycle)")
    table = _scenario_table(base, seen + (p.resolve(),))
    table.pop("name", None)  # a scenario is named by its own file, not its base's
    return _merged(table, raw)


def load_scenario(path: str | Path) -> tuple[Scenario, Path]:
    """Read and validate a scenario TOML; returns the model and the file's directory.

    Raises ``ConfigError`` naming the file, the field and the reason.
    """
    p = Path(path)
    raw = _scenario_table(p)
    raw.setdefault("name", p.stem)
    try:
        sc = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(str(p), exc)) from exc
    return sc, p.parent.resolve()


def bundled_experiments() -> dict[str, Path]:
    """The sweeps shipped in ``configs/experiments/`` (docs/results.md's figures), by name."""
    from importlib import resources

    root = Path(str(resources.files("dfcoa_net.configs"))) / "experiments"
    return {p.stem: p for p in sorted(root.glob("*.toml"))}


def load_experiment(path: str | Path) -> ExperimentConfig:
    """Read and validate an experiment TOML; ``ConfigError`` names the file, field, reason."""
    p = Path(path)
    data = _read_toml(p)
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(str(p), exc)) from exc

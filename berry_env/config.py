"""Scene and sensor configuration: YAML defaults under ``configs/``, overridable by
``gym.make`` kwargs and per episode by ``reset(options=...)``.

Every randomised quantity of a scene has its range here, in the units the
field names say (mm and deg at this edge, converted to SI when the scene is
sampled).  An unknown key, a value of the wrong type or an empty range is a
ValueError that names the key and the valid keys.
"""

from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from typing import Any

try:  # pyyaml when it is there (it comes with the train extra); a subset parser otherwise
    import yaml
except ImportError:  # pragma: no cover - exercised by tests through _parse_flat_yaml
    yaml = None

# key -> kind; "range" = [low, high] numbers, "irange" = [low, high] integers,
# "fraction" = a number in [0, 1], "number" = a finite number, "positive" = > 0,
# "int" = an integer >= 0, "bool" = true/false
SCENE_SCHEMA: dict[str, str] = {
    "clusters": "irange",
    "cluster_spacing_mm": "range",
    "neighbours": "irange",
    "neighbour_distance_mm": "range",
    "neighbour_height_mm": "range",
    "unripe_fraction": "fraction",
    "leaves": "irange",
    "leaf_size_mm": "range",
    "leaf_distance_mm": "range",
    "leaf_height_mm": "range",
    "ripe_diameter_mm": "range",
    "ripe_diameter_mean_mm": "positive",
    "ripe_diameter_std_mm": "positive",
    "unripe_diameter_mm": "range",
    "stem_length_mm": "range",
    "stem_diameter_mm": "range",
    "berry_tilt_deg": "range",
    "target_offset_mm": "range",
    "start_below_mm": "range",
    "sunlight": "range",
    "sunlight_std": "number",
    "sunlight_time_constant_s": "positive",
    "detection_sigma_mm": "number",
    "detection_occlusion_sigma_mm": "number",
    "diameter_sigma_mm": "number",
    "diameter_occlusion_sigma_mm": "number",
    "container_capacity": "int",
    "bruise_force_n": "positive",
    "drop_height_mm": "positive",
}

SENSOR_SCHEMA: dict[str, str] = {
    "led_filter": "bool",
    "read_noise": "number",
    "full_sun_ambient": "number",
    "signal_at_peak": "positive",
    "falloff_exponent": "positive",
    "adc_full_scale": "int",
    "calibration": "choice:measured,ideal",
}

SCENE_NAMES = ("pick_isolated", "pick_cluster", "pick_dense", "harvest")


def config_dir() -> Path:
    """The folder of the shipped YAML files: ``berry_env/configs``, a link to the
    repository's ``configs/`` in a checkout and a copy of it in an installed package."""
    return Path(str(resources.files("berry_env") / "configs"))


def _parse_scalar(text: str):
    t = text.strip()
    if t in ("true", "True"):
        return True
    if t in ("false", "False"):
        return False
    if t in ("null", "~", ""):
        return None
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def _parse_flat_yaml(text: str, where: str) -> dict:
    """The YAML subset of berry_env's scene and sensor files: one ``key: value`` a line, values
    scalars or flow lists ``[a, b]``, ``#`` comments.  So that ``berry_env`` needs no pyyaml."""
    out: dict = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if line[0].isspace() or ":" not in line:
            raise ValueError(f"{where}:{n}: only flat 'key: value' lines are supported without pyyaml: {raw!r}")
        key, value = line.split(":", 1)
        value = value.strip()
        if value.startswith("[") and value.endswith("]"):
            inner = value[1:-1].strip()
            out[key.strip()] = [_parse_scalar(v) for v in inner.split(",")] if inner else []
        else:
            out[key.strip()] = _parse_scalar(value)
    return out


def _load_yaml(path: Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    data = (yaml.safe_load(text) if yaml is not None else _parse_flat_yaml(text, str(path))) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def _check_value(key: str, kind: str, value: Any, where: str) -> Any:
    def bad(why: str) -> ValueError:
        return ValueError(f"{where}: {key} = {value!r} {why}")

    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    if kind in ("range", "irange"):
        if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(number(v) for v in value)):
            raise bad("must be [low, high], two finite numbers")
        if kind == "irange" and not all(float(v).is_integer() and v >= 0 for v in value):
            raise bad("must be [low, high], two integers >= 0")
        if value[0] > value[1]:
            raise bad("is an empty range (low > high)")
        return [int(v) for v in value] if kind == "irange" else [float(v) for v in value]
    if kind == "fraction":
        if not (number(value) and 0.0 <= value <= 1.0):
            raise bad("must be a number in [0, 1]")
        return float(value)
    if kind == "number":
        if not (number(value) and value >= 0):
            raise bad("must be a finite number >= 0")
        return float(value)
    if kind == "positive":
        if not (number(value) and value > 0):
            raise bad("must be a finite number > 0")
        return float(value)
    if kind == "int":
        if not (number(value) and float(value).is_integer() and value >= 0):
            raise bad("must be an integer >= 0")
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad("must be true or false")
        return value
    if kind.startswith("choice:"):
        choices = kind.split(":", 1)[1].split(",")
        if value not in choices:
            raise bad(f"must be one of {choices}")
        return value
    raise AssertionError(kind)


def require_finite_numbers(values: dict, what: str) -> None:
    """ValueError naming the first entry of ``values`` that is not a finite number (bools excluded)."""
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            raise ValueError(f"{what} {name} must be a finite number, got {value!r}")


def validate(values: dict, schema: dict[str, str], where: str, complete: bool) -> dict:
    """Check keys and values against ``schema``; with ``complete`` every key must be present."""
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected a mapping of settings, got {values!r}")
    unknown = sorted(set(values) - set(schema))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(schema)}")
    if complete:
        missing = sorted(set(schema) - set(values))
        if missing:
            raise ValueError(f"{where}: missing key(s) {missing}")
    return {k: _check_value(k, schema[k], v, where) for k, v in values.items()}


def load_scene(name_or_path: str) -> dict:
    """The scene config ``configs/scenes/<name>.yaml`` (or a path to one), validated."""
    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / "scenes" / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ValueError(f"unknown scene {name_or_path!r}; shipped scenes: {list(SCENE_NAMES)}")
    return validate(_load_yaml(path), SCENE_SCHEMA, str(path), complete=True)


def load_sensor(name_or_path: str = "sensors") -> dict:
    """The sensor config ``configs/<name>.yaml`` (or a path to one), validated."""
    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / f"{name_or_path}.yaml"
    return validate(_load_yaml(path), SENSOR_SCHEMA, str(path), complete=True)


def merged(base: dict, overrides: dict | None, schema: dict[str, str], where: str) -> dict:
    """A copy of ``base`` with validated ``overrides`` on top."""
    out = copy.deepcopy(base)
    if overrides:
        out.update(validate(overrides, schema, where, complete=False))
    return out

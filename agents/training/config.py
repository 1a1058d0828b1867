"""What every training config shares: its keys checked against the valid and required ones, and
the command line's overrides set on it."""

from __future__ import annotations

from pathlib import Path


def check_config_keys(cfg: dict, valid: set, required: set, path: str | Path) -> dict:
    """``cfg`` (read from ``path``), or ValueError naming its unknown or missing keys."""
    unknown = sorted(set(cfg) - valid)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; valid keys: {sorted(valid)}")
    missing = sorted(required - set(cfg))
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing}")
    return cfg


def with_overrides(cfg: dict, **values) -> dict:
    """``cfg`` with the command line's overrides set (the keys given a value other than None)."""
    cfg.update({key: value for key, value in values.items() if value is not None})
    return cfg


__all__ = ["check_config_keys", "with_overrides"]

"""Strawberries: the one shape model (paper Table I, Eq. 12)."""

from berry_env.berry.shape import (
    CONE_APEX_ANGLE,
    PRINTED_EQ12_LENGTH_RATIO,
    SHOULDER_TO_CAL_RATIO,
    SHOULDER_TO_TOP_RATIO,
    BerryShape,
)

__all__ = [
    "CONE_APEX_ANGLE",
    "PRINTED_EQ12_LENGTH_RATIO",
    "SHOULDER_TO_CAL_RATIO",
    "SHOULDER_TO_TOP_RATIO",
    "BerryShape",
]

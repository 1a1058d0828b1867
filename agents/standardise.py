"""The module path ``agents.standardise`` that model zips saved with a standardising extractor
record (cloudpickle stores the extractor's class by module and name); the extractor is
``agents.inference.standardise``'s."""

from agents.inference.standardise import MIN_STD, StandardisingExtractor, set_statistics

__all__ = ["MIN_STD", "StandardisingExtractor", "set_statistics"]

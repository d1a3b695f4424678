"""Projection patterns: the codings (:mod:`sim.patterns.codes`), the registry of pattern
families (:mod:`sim.patterns.families`), pattern sets and their projector images
(:mod:`sim.patterns.sets`), the window uniqueness analysis (:mod:`sim.patterns.uniqueness`) and
Fig. 7's penalty (:mod:`sim.patterns.penalty`)."""

from sim.patterns import (
    decodable,  # noqa: E402,F401  (registers the structured-light sets)
    dots,  # noqa: E402,F401  (registers the dot patterns)
)
from sim.patterns.families import (
    FAMILIES,
    SINGLE_SHOT_FAMILY,
    FamilyParameter,
    PatternFamily,
    StripeBits,
    get_family,
    register_family,
)
from sim.patterns.sets import PatternSet, array_sha256, pattern_set, single_shot_snb

__all__ = ["FAMILIES", "SINGLE_SHOT_FAMILY", "FamilyParameter", "PatternFamily", "PatternSet",
           "StripeBits", "array_sha256", "get_family", "register_family", "pattern_set",
           "single_shot_snb"]

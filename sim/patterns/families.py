"""The registry of pattern families: what a family's builder returns (:class:`StripeBits`
for a family of stripe planes, the whole set for a one-image family), its parameters
(:class:`FamilyParameter`), the record of a family (:class:`PatternFamily`) in
:data:`FAMILIES`, and :func:`register_family`. The families themselves are registered in
:mod:`sim.patterns.sets`, which builds their images: the stripe families, ``single-shot`` (the
SNB in one image) and ``none`` (the projector off).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sim.patterns.codes import int_at_least

#: ``PatternSet.family`` of the single-shot SNB image (``sim.patterns.single_shot_snb``).
SINGLE_SHOT_FAMILY = "snb-single-shot"


_COMMON_ARGUMENTS = ("width", "height", "stripe_px")
_NAME_RE = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")
#: the kinds of family: "stripes" (column stripe planes, the builder returns StripeBits),
#: "image" (the builder returns the whole PatternSet), "off" (the projector off: no set)
KINDS = ("stripes", "image", "off")
#: names a family may not take: the single-shot set's recorded name
_RESERVED_NAMES = (SINGLE_SHOT_FAMILY,)


@dataclass(frozen=True)
class StripeBits:
    """What a family's builder returns: the stripe bits of one period, before tiling.

    Attributes
    ----------
    planes : uint8 array (T, period), values 0 or 1
        Bit ``t`` of stripe ``j`` of the period (plane 0 = frame 0).
    sequence : int64 array (period,) or None
        The stripe codes of the period (None where there is no code sequence, e.g. random).
    params : dict
        Family-specific JSON-ready entries of :attr:`PatternSet.params` (k, seed, code_map ...).
    """

    planes: np.ndarray
    sequence: np.ndarray | None
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FamilyParameter:
    """One integer keyword argument of a family's builder (also ``--flag`` of the CLI).

    ``default`` None means "the builder chooses" (e.g. planes that follow from k); ``minimum``
    and ``maximum`` (None: no bound; set it where the value sizes an allocation) are checked
    before the builder is called; ``help`` is one short phrase for this family.
    """

    name: str
    default: int | None
    help: str
    minimum: int = 1
    cli_flag: str = ""  # "" -> "--" + name with "_" -> "-"
    maximum: int | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"a family parameter name must be a Python identifier, got "
                             f"{self.name!r}; pass e.g. 'n_levels'")
        if self.name in _COMMON_ARGUMENTS or self.name == "family":
            raise ValueError(f"parameter {self.name!r} is common to every family; declare only "
                             "the family's own parameters")
        if self.maximum is not None:
            int_at_least(f"maximum of parameter {self.name}", self.maximum, self.minimum)
        if self.default is not None:
            int_at_least(f"default of parameter {self.name}", self.default, self.minimum)
            if self.maximum is not None and self.default > self.maximum:
                raise ValueError(f"default {self.default} of parameter {self.name} is above its "
                                 f"maximum {self.maximum}; pass a default <= the maximum")
        if not self.cli_flag:
            object.__setattr__(self, "cli_flag", "--" + self.name.replace("_", "-"))
        elif not self.cli_flag.startswith("--"):
            raise ValueError(f"cli_flag must start with '--', got {self.cli_flag!r}")


@dataclass(frozen=True)
class PatternFamily:
    """One registered pattern family (see :func:`register_family`).

    Attributes
    ----------
    name : str
        Key in :data:`FAMILIES`, ``PatternSet.family``, the CLI's family argument.
    build : callable
        ``build(*, width, height, stripe_px, **parameters) -> StripeBits``; ``parameters`` are
        this family's :attr:`parameters`, checked and with defaults filled in.
    description : str
        One line for help texts.
    default_planes : int
        Number of images T with the default parameters.
    parameters : tuple of FamilyParameter
        The family's own keyword arguments of :func:`pattern_set`, in builder order.
    label : str
        How figures and tables name it ("SNB", "GRAY", "RAND"); default the name.
    kind : str
        "stripes" (the builder returns StripeBits), "image" (the builder returns the whole
        PatternSet) or "off" (the projector off: :func:`pattern_set` returns None).
    """

    name: str
    build: Callable[..., StripeBits] | None
    description: str
    default_planes: int
    parameters: tuple[FamilyParameter, ...] = ()
    label: str = ""
    kind: str = "stripes"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the family's own keyword arguments."""
        return tuple(p.name for p in self.parameters)


#: The pattern families by name, in registration order; add one with :func:`register_family`.
FAMILIES: dict[str, PatternFamily] = {}


def register_family(
    name: str,
    build: Callable[..., StripeBits],
    *,
    description: str,
    default_planes: int,
    parameters: Sequence[FamilyParameter] = (),
    label: str = "",
    kind: str = "stripes",
) -> PatternFamily:
    """Add a pattern family to :data:`FAMILIES`; returns its record.

    The family then works in :func:`pattern_set`, :meth:`PatternSet.from_dict`,
    ``activestereo patterns|uniqueness NAME`` (one ``--flag`` per parameter),
    ``activestereo render --pattern NAME`` and the ``pattern`` of sweep and bench points.
    ``name``: lower case words joined by "-"; ``label``: its name in figures (default the
    name); ``kind``: see :class:`PatternFamily`.
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"family name must be lower-case words joined by '-', got {name!r}; "
                         "pass e.g. 'my-code'")
    if name in FAMILIES or name in _RESERVED_NAMES:
        raise ValueError(f"pattern family {name!r} is already taken; pick another name")
    if kind not in KINDS:
        raise ValueError(f"kind of family {name} must be one of {', '.join(KINDS)}, got "
                         f"{kind!r}")
    if not callable(build) and not (kind == "off" and build is None):
        raise ValueError(f"build of family {name} must be callable, got {build!r}")
    if not isinstance(description, str) or not description.strip():
        raise ValueError(f"family {name} needs a one-line description, got {description!r}")
    default_planes = int_at_least("default_planes", default_planes, 0 if kind == "off" else 1,
                                   f" (images of {name} with default parameters)")
    parameters = tuple(parameters)
    if not all(isinstance(p, FamilyParameter) for p in parameters):
        raise ValueError(f"parameters of family {name} must be FamilyParameter records")
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise ValueError(f"family {name} declares a parameter twice: {names}")
    for p in parameters:
        for other in FAMILIES.values():
            for q in other.parameters:
                if q.name == p.name and q.cli_flag != p.cli_flag:
                    raise ValueError(f"parameter {p.name} of {name} has flag {p.cli_flag} but "
                                     f"{other.name} uses {q.cli_flag}; pass cli_flag="
                                     f"{q.cli_flag!r}")
    family = PatternFamily(name=name, build=build, description=description.strip(),
                           default_planes=default_planes, parameters=parameters,
                           label=str(label or name), kind=kind)
    FAMILIES[name] = family
    return family


def get_family(name: str) -> PatternFamily:
    """The registered :class:`PatternFamily` called ``name`` (ValueError naming the choices)."""
    family = FAMILIES.get(name) if isinstance(name, str) else None
    if family is None:
        raise ValueError(f"unknown pattern family {name!r}; pass one of {', '.join(FAMILIES)}")
    return family


def family_arguments(family: PatternFamily, seed, given: dict) -> dict:
    """The family's keyword arguments: given values checked, the others at their defaults."""
    given = {n: v for n, v in given.items() if v is not None}
    for n in given:
        if n not in family.parameter_names:
            users = [f.name for f in FAMILIES.values() if n in f.parameter_names]
            takes = ", ".join(family.parameter_names) or "no parameters of its own"
            where = (f"{n} applies to {', '.join(users)} only" if users
                     else f"no registered family takes {n}")
            raise ValueError(f"{family.name} takes {takes}; {where}; leave {n} out")
    arguments = {}
    for p in family.parameters:
        value = seed if p.name == "seed" else given.get(p.name)
        if value is None:
            value = p.default
        else:
            value = int_at_least(p.name, value, p.minimum, f" ({family.name}: {p.help})")
            if p.maximum is not None and value > p.maximum:
                raise ValueError(f"{p.name} ({p.cli_flag}) of {family.name} must be <= "
                                 f"{p.maximum}, got {value}; pass a value <= {p.maximum}")
        arguments[p.name] = value
    return arguments


def checked_bits(name: str, bits) -> StripeBits:
    """The builder's result, checked: uint8 0/1 planes (T, period), int64 codes or None."""
    hint = ("; a family builder must return StripeBits(planes uint8 (T, period) of 0/1, "
            "sequence int64 (period,) or None, params dict)")
    if not isinstance(bits, StripeBits):
        raise ValueError(f"family {name}'s builder returned {type(bits).__name__}{hint}")
    planes = bits.planes
    if not isinstance(planes, np.ndarray) or planes.dtype != np.uint8 or planes.ndim != 2 \
            or 0 in planes.shape or planes.max() > 1:
        raise ValueError(f"family {name}'s builder returned bad planes{hint}")
    seq = bits.sequence
    if seq is not None and (not isinstance(seq, np.ndarray) or seq.dtype != np.int64
                            or seq.shape != (planes.shape[1],)):
        raise ValueError(f"family {name}'s builder returned a bad sequence{hint}")
    if not isinstance(bits.params, dict):
        raise ValueError(f"family {name}'s builder returned params that are not a dict{hint}")
    return bits



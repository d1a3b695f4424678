"""The settings of the reproduction (ReproduceConfig) and their checks before any work."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from numbers import Integral
from pathlib import Path

import scenes
from experiments.harness.point import patterns_for_rig
from experiments.paper import claims as paper_claims
from sim import patterns as pattern_lib
from sim.geometry import Rig
from sim.render.lens import Optics
from sim.sensor import SensorModel

__all__ = ["InputError", "ReproduceConfig", "check_inputs"]

# The per-pixel stddev over noise trials (metrics.disparity_std_over_trials) needs two
# captures to measure a spread.
MIN_TRIALS = 2


def first_scored_frame(wt) -> int:
    """Index of the first scored dynamic frame: the first with a full window of the largest
    w_t (frames 0 .. max(w_t) - 1) behind it; earlier frames only warm the window."""
    return max(wt) - 1


def min_dynamic_frames(wt) -> int:
    """Fewest stop-motion frames that leave one scored frame for the largest w_t."""
    return first_scored_frame(wt) + 1


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of the reproduction (defaults fit a 2-core machine in minutes).

    scale: rig resolution factor (1.0 = 640x480 cameras, 1024x768 projector).
    trials: noise realisations for the per-pixel standard deviation (the paper's "stddev").
    scene, dynamic_scene: the static scene and the one that moves (Table I's two halves).
    wt: the temporal windows of Table I, in frames.
    stripe_px: stripe width in projector px (None: 4 per 1024 projector px, scaled with the
    projector, as a point's).
    frames: stop-motion frames of the dynamic scene; frames before ``max(wt) - 1`` only warm the
    temporal window, the rest are scored.
    window: spatial (wx, wy) of space-time stereo (the paper's 5 x 3); block_window: the
    square window of ordinary block stereo (Fig. 1, the paper's 5 x 5).
    cache: read and write the render cache (:mod:`sim.cache`); False renders everything.
    optics: the renders' thin-lens optics (:class:`sim.render.lens.Optics`; default the rig's
        lenses), None = sharp (ideal pinholes, ``experiments/reference/sharp/``).
    sharp_comparison: with thin-lens ``optics``, also run the whole reproduction with sharp
        optics into ``out/sharp/``; the report, claims.md and table1.md show its claims and
        Table I beside these (the claims that change are named).
    """

    out: str = "results/paper"
    scale: float = 1.0
    scene: str = "table"
    dynamic_scene: str = "table-moving"
    scene_cloud: str = "hand"
    scene_offbaseline: str = "slanted"
    patterns: tuple[str, ...] = ("snb", "random", "gray")
    wt: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    trials: int = 20
    frames: int = 13
    window: tuple[int, int] = (5, 3)
    block_window: tuple[int, int] = (5, 5)
    lr_tolerance: float = 1.0
    projector_offset_off: tuple[float, float, float] = (0.0, -0.08, 0.0)
    offset_sweep_m: tuple[float, ...] = (0.16, 0.32)
    passive_ambient: float = 150.0
    stripe_px: int | None = None
    seed: int = 0
    sensor: SensorModel = field(default_factory=SensorModel)
    cache: bool = True
    optics: object = field(default_factory=Optics)
    sharp_comparison: bool = True

    def __post_init__(self):
        """Check the settings that need no scene or rig (see :func:`check_inputs` for the
        rest); ValueError naming the field and what it needs."""
        if self.trials < MIN_TRIALS:
            raise ValueError(f"trials must be >= {MIN_TRIALS} for a standard deviation, got "
                             f"{self.trials}")
        if not self.wt or min(self.wt) < 1:
            raise ValueError(f"wt must be temporal window sizes >= 1, got {self.wt}")
        absent = sorted({w for ws in paper_claims.required_wt_values().values() for w in ws}
                        - set(self.wt))
        if absent:
            needs = "; ".join(f"{what} w_t = {', '.join(map(str, ws))}"
                              for what, ws in paper_claims.required_wt_values().items())
            raise ValueError(f"wt must include w_t = {', '.join(map(str, absent))} "
                             f"({needs}), got {self.wt}")
        if self.frames < min_dynamic_frames(self.wt):
            raise ValueError(f"frames ({self.frames}) must be >= the largest "
                             f"w_t ({max(self.wt)})")
        for name in ("snb", "random", "gray"):
            if name not in self.patterns:
                raise ValueError(f"patterns must include {name!r} (Table I compares snb, random "
                                 f"and gray), got {self.patterns}")
        if self.stripe_px is not None and (isinstance(self.stripe_px, bool) or not isinstance(
                self.stripe_px, Integral) or self.stripe_px < 1):
            raise ValueError(f"stripe_px must be an integer >= 1 (projector px), or None for "
                             f"4 per 1024 projector px, got {self.stripe_px!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, Integral) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0 (numpy seeds), got {self.seed!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sensor"] = self.sensor.to_dict()
        del d["optics"]
        if self.optics is not None:  # absent when sharp: the settings of before optics existed
            d["optics"] = self.optics.to_dict()
        if self.stripe_px is None:  # absent at its default: the settings of before it existed
            del d["stripe_px"]
        del d["cache"]  # the same bytes with or without it: not a setting of the results
        del d["sharp_comparison"]  # a second run beside this one, not a setting of its stages
        return d


class InputError(ValueError):
    """A setting of :class:`ReproduceConfig` that cannot work: ``field`` names it,
    ``problem`` says what is wrong and what would work."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


def _scene_names(moving: bool) -> str:
    """The built-in scenes that move (or do not), comma-separated."""
    return ", ".join(n for n in scenes.builtin_names()
                     if scenes.load_scene(n).is_dynamic == moving)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError("out", f"{out} is a file; pass a folder (created if absent)")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError("out", f"{parent} is a file, so {out} cannot be created; pass a "
                                "folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError("out", f"cannot write in {parent}; pass a folder you can write to")


def check_inputs(config: ReproduceConfig) -> None:
    """Check, before any rendering, what :func:`reproduce` will need from ``config``: a
    writable output folder, rigs at ``scale`` whose images hold the matching windows, every
    pattern drawable for their projector, and scenes that exist (the static one still, the
    dynamic one moving). Raises :class:`InputError` naming the field. Takes about a second.
    """
    _check_out(Path(config.out))
    rigs = []
    for offset in ((0.0, 0.0, 0.0), config.projector_offset_off,
                   *((0.0, -dy, 0.0) for dy in config.offset_sweep_m)):
        try:
            rigs.append(Rig.default(config.scale, projector_offset=offset))
        except ValueError as exc:
            raise InputError("scale", str(exc)) from None
    rig = rigs[0]
    w, h = rig.left.width, rig.left.height
    wx = max(config.window[0], config.block_window[0])
    wy = max(config.window[1], config.block_window[1])
    if wx > w or wy > h:
        raise InputError("scale", f"gives {w}x{h} images, smaller than the {wx}x{wy} matching "
                                  "windows; pass a larger scale")
    for family in (*config.patterns, "single-shot"):
        if family not in pattern_lib.FAMILIES:
            raise InputError("patterns", f"unknown pattern family {family!r}; pass some of "
                                         f"{', '.join(pattern_lib.FAMILIES)}")
        try:
            patterns_for_rig(family, rig, stripe_px=config.stripe_px, seed=config.seed)
        except ValueError as exc:
            field = "stripe_px" if "stripe_px" in str(exc) else "scale"
            raise InputError(field, f"the {family} pattern does not fit the "
                                      f"{rig.projector.width}x{rig.projector.height} "
                                      f"projector: {exc}") from None
    loaded = {}
    for field_name, frames in (("scene", None), ("dynamic_scene", config.frames),
                               ("scene_cloud", None), ("scene_offbaseline", None)):
        try:
            loaded[field_name] = scenes.load_scene(getattr(config, field_name), frames=frames)
        except ValueError as exc:
            raise InputError(field_name, str(exc)) from None
    if loaded["scene"].is_dynamic:
        raise InputError("scene", f"{config.scene!r} moves, but the static "
                                         "scores and stddev need a still scene; pass one of "
                                         f"{_scene_names(moving=False)}")
    if not loaded["dynamic_scene"].is_dynamic:
        raise InputError("dynamic_scene", f"{config.dynamic_scene!r} does not move, so the "
                                          "dynamic columns would have no moving region; pass "
                                          f"one of {_scene_names(moving=True)}")

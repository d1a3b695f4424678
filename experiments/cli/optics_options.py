"""The optics options of ``render``, ``reproduce``, ``pipeline`` and ``subpixel``: ``--optics
thin-lens`` (the default: the rig's lenses, :class:`sim.render.lens.Optics`) or ``--optics
sharp`` (ideal pinholes), and each lens setting, with the names of the point parameters."""

from __future__ import annotations

from experiments.cli.argument_types import non_negative_number, number, positive_number

#: an f-number: > 0, inf for a pinhole
f_number = number(minimum=0, exclusive_minimum=True, allow_inf=True, hint="(inf = pinhole)")
OPTICS = ("thin-lens", "sharp")


def _option(setting: str) -> str:
    """The command-line option of a lens setting: camera_psf -> --camera-psf."""
    return "--" + setting.replace("_", "-")


def add_optics_options(parser, *, sharp_psf: bool = False) -> None:
    """Add --optics and the lens settings, their help naming the defaults; ``sharp_psf``:
    --projector-psf also applies to sharp optics (a pinhole projector with that PSF)."""
    from sim.render.lens import Optics

    d = Optics()
    group = parser.add_argument_group(
        "optics", "thin-lens cameras and projector (docs/render-model.md, 'Optics')")
    group.add_argument("--optics", choices=OPTICS, nargs="?", const="thin-lens",
                       default=None,
                       help=f"thin-lens (the default: cameras f/{d.camera.f_number:g}, PSF "
                            f"sigma {d.camera.psf_px:g} px; projector f/{d.projector.f_number:g},"
                            f" PSF sigma {d.projector.psf_px:g} px; both focused at "
                            f"{d.camera.focus_m:g} m) or sharp (ideal pinholes, sharp at every "
                            "depth)")
    group.add_argument("--camera-psf", type=non_negative_number, default=None, metavar="PX",
                       help=f"camera PSF, Gaussian sigma in camera px (default "
                            f"{d.camera.psf_px:g})")
    sharp = "; with --optics sharp, a pinhole projector's PSF (default 0)" if sharp_psf else ""
    group.add_argument("--projector-psf", type=non_negative_number, default=None, metavar="PX",
                       help=f"projector PSF, Gaussian sigma in projector px (default "
                            f"{d.projector.psf_px:g}{sharp})")
    group.add_argument("--camera-f-number", type=f_number, default=None, metavar="N",
                       help=f"the cameras' f-number (default {d.camera.f_number:g}; inf = "
                            "pinhole, no defocus)")
    group.add_argument("--projector-f-number", type=f_number, default=None, metavar="N",
                       help=f"the projector's f-number (default {d.projector.f_number:g}; inf = "
                            "pinhole, no defocus)")
    group.add_argument("--focus-m", type=positive_number, default=None, metavar="M",
                       help=f"focus distance of the cameras and the projector, metres (default "
                            f"{d.camera.focus_m:g})")


def optics_from_args(args, *, sharp_psf: bool = False, base=None):
    """(Optics or None for --optics sharp, the projector PSF of sharp optics in projector px)
    of the parsed options, the lens settings put into ``base`` (default ``Optics()``; a
    preset's lenses, or "sharp" for a preset of pinholes, which --optics overrides);
    ValueError (one line) for a lens setting that sharp optics have not (all of them, but
    --projector-psf where ``sharp_psf``)."""
    from sim.render.lens import LENS_SETTINGS, Optics

    settings = {name: getattr(args, name, None) for name in LENS_SETTINGS}
    chosen = getattr(args, "optics", None) or ("sharp" if base == "sharp" else "thin-lens")
    if chosen == "sharp":
        allowed = ("projector_psf",) if sharp_psf else ()
        given = [_option(n) for n, v in settings.items() if v is not None and n not in allowed]
        if given:
            raise ValueError(f"{given[0]} sets a thin lens, which --optics sharp (ideal "
                             f"pinholes) has not; drop {given[0]} or pass --optics thin-lens")
        return None, settings["projector_psf"] or 0.0
    lenses = base if isinstance(base, Optics) else Optics()
    return lenses.adjusted(**settings), 0.0

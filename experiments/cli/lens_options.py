"""The lens options of ``render``, ``reproduce`` and ``pipeline``: thin-lens optics by default
(:class:`sim.render.lens.Optics`), ``--sharp`` for ideal pinholes, and each lens setting."""

from __future__ import annotations

from experiments.cli.argument_types import non_negative_number, number, positive_number

#: an f-number: > 0, inf for a pinhole
f_number = number(minimum=0, exclusive_minimum=True, allow_inf=True, hint="(inf = pinhole)")


def _option(setting: str) -> str:
    """The command-line option of a lens setting: camera_psf -> --camera-psf."""
    return "--" + setting.replace("_", "-")


def add_lens_options(parser) -> None:
    """Add --sharp / --optics and the lens settings, their help naming the defaults."""
    from sim.render.lens import Optics

    d = Optics()
    group = parser.add_argument_group(
        "optics", "thin-lens cameras and projector (docs/render-model.md, 'Optics')")
    kind = group.add_mutually_exclusive_group()
    kind.add_argument("--sharp", action="store_true",
                      help="ideal pinhole optics, sharp at every depth")
    kind.add_argument("--optics", action="store_true",
                      help=f"thin-lens optics, the default: cameras f/{d.camera.f_number:g}, "
                           f"PSF sigma {d.camera.psf_px:g} px; projector "
                           f"f/{d.projector.f_number:g}, PSF sigma {d.projector.psf_px:g} px; "
                           f"both focused at {d.camera.focus_m:g} m")
    group.add_argument("--camera-psf", type=non_negative_number, default=None, metavar="PX",
                       help=f"camera PSF, Gaussian sigma in camera px (default "
                            f"{d.camera.psf_px:g})")
    group.add_argument("--projector-psf", type=non_negative_number, default=None, metavar="PX",
                       help=f"projector PSF, Gaussian sigma in projector px (default "
                            f"{d.projector.psf_px:g})")
    group.add_argument("--camera-f-number", type=f_number, default=None, metavar="N",
                       help=f"the cameras' f-number (default {d.camera.f_number:g}; inf = "
                            "pinhole, no defocus)")
    group.add_argument("--projector-f-number", type=f_number, default=None, metavar="N",
                       help=f"the projector's f-number (default {d.projector.f_number:g}; inf = "
                            "pinhole, no defocus)")
    group.add_argument("--focus-m", type=positive_number, default=None, metavar="M",
                       help=f"focus distance of the cameras and the projector, metres (default "
                            f"{d.camera.focus_m:g})")


def optics_from_args(args):
    """The Optics of the parsed lens options (None for --sharp); ValueError (one line) for a
    lens setting given with --sharp."""
    from sim.render.lens import LENS_SETTINGS, Optics

    settings = {name: getattr(args, name, None) for name in LENS_SETTINGS}
    given = [_option(name) for name, value in settings.items() if value is not None]
    if getattr(args, "sharp", False):
        if given:
            raise ValueError(f"{given[0]} sets a thin lens, which --sharp (ideal pinholes) has "
                             f"not; drop --sharp or {given[0]}")
        return None
    return Optics().adjusted(**settings)

"""The lens options of ``render``, ``reproduce`` and ``pipeline``: thin-lens optics by default
(:class:`sim.render.lens.Optics`), ``--sharp`` for ideal pinholes, and each lens setting."""

from __future__ import annotations

from experiments.commands.argument_types import non_negative_number, number, positive_number

#: an f-number: > 0, inf for a pinhole
f_number = number(minimum=0, exclusive_minimum=True, allow_inf=True, hint="(inf = pinhole)")

#: option -> (lens, Lens field)
LENS_OPTIONS = {"--camera-psf": ("camera", "psf_px"), "--projector-psf": ("projector", "psf_px"),
                "--camera-f-number": ("camera", "f_number"),
                "--projector-f-number": ("projector", "f_number"),
                "--focus-m": (("camera", "projector"), "focus_m")}


def _dest(option: str) -> str:
    return option.lstrip("-").replace("-", "_")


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
    from dataclasses import replace

    from sim.render.lens import Optics

    given = [o for o in LENS_OPTIONS if getattr(args, _dest(o), None) is not None]
    if getattr(args, "sharp", False):
        if given:
            raise ValueError(f"{given[0]} sets a thin lens, which --sharp (ideal pinholes) has "
                             f"not; drop --sharp or {given[0]}")
        return None
    base = Optics()
    changes = {"camera": {}, "projector": {}}
    for option in given:
        devices, name = LENS_OPTIONS[option]
        for device in (devices if isinstance(devices, tuple) else (devices,)):
            changes[device][name] = getattr(args, _dest(option))
    return Optics(camera=replace(base.camera, **changes["camera"]),
                  projector=replace(base.projector, **changes["projector"]))

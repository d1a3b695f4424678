"""The surfaces of a scene file's objects: textures (seeded noise, checker, stripes) and materials
(Mitsuba's BSDF plugins with their checked keys and defaults, docs/render-model.md 'Materials')."""

from __future__ import annotations

import math

import numpy as np

from scenes import primitives
from scenes.limits import check_memory, format_gib, memory_limit
from scenes.scene import MATERIAL_TYPES, Material
from scenes.spec_values import SpecContext, short_repr, spec_integer, spec_mapping, spec_number

TEXTURE_KEYS = ("type", "scale", "seed", "contrast", "resolution")


TEXTURE_DEFAULT_SCALE = {"noise": 32.0, "checker": 8.0, "stripes": 16.0}


#: Named metals of ``roughconductor`` (Mitsuba's measured conductor data, turned into the mono
#: variant's eta and k when the scene is loaded).
METALS = ("Ag", "Al", "Au", "Be", "Cr", "Cu", "Hg", "Ir", "K", "Li", "Mo", "Na_palik", "Nb",
          "Ni_palik", "Rh", "Ta", "TiN", "V_palik", "W", "none")


_UNIT = (0.0, 1.0)


_ALPHA = (0.001, 1.0)  # Mitsuba's microfacet alpha: 0 would be a smooth (delta) surface


_IOR = (1.001, 4.0)


#: material type -> {key: (range (lo, hi) or "metal", default or None, unit)}; every key but
#: ``type``. Defaults are written into the material, so capture.json records every value.
MATERIAL_PARAMS = {
    "diffuse": {"albedo": (_UNIT, None, "diffuse reflectance")},
    "roughplastic": {"albedo": (_UNIT, 0.5, "diffuse reflectance"),
                     "specular": (_UNIT, 1.0, "specular reflectance"),
                     "roughness": (_ALPHA, 0.1, "Mitsuba's GGX alpha"),
                     "ior": (_IOR, 1.49, "interior index of refraction")},
    "roughconductor": {"metal": ("metal", None, "a named metal"),
                       "eta": ((0.01, 20.0), None, "real part of the index of refraction"),
                       "k": ((0.0, 50.0), None, "imaginary part of the index of refraction"),
                       "roughness": (_ALPHA, 0.1, "Mitsuba's GGX alpha")},
    "dielectric": {"ior": (_IOR, 1.5, "interior index of refraction")},
    "thindielectric": {"ior": (_IOR, 1.5, "interior index of refraction")},
    "principled": {"base_color": (_UNIT, 0.5, "base colour"), "metallic": (_UNIT, 0.0, ""),
                   "roughness": (_UNIT, 0.5, "principled roughness"),
                   "specular": (_UNIT, 0.5, ""), "spec_tint": (_UNIT, 0.0, ""),
                   "spec_trans": (_UNIT, 0.0, "specular transmission"),
                   "sheen": (_UNIT, 0.0, ""), "clearcoat": (_UNIT, 0.0, ""),
                   "clearcoat_gloss": (_UNIT, 0.0, ""),
                   "ior": (_IOR, None, "index of refraction (overrides specular)")},
}


def _texture_bytes(kind: str, width: int, height: int, scale: float) -> float:
    """Peak bytes of primitives.procedural_texture: float64 (h, w) temporaries (about 9 per
    texel for noise, 3 otherwise) and the noise's finest random lattice (4 * scale cells
    across u)."""
    if kind != "noise":
        return 24.0 * width * height
    lattice = (math.ceil(4 * scale * height / width) + 3) * (math.ceil(4 * scale) + 3)
    return 72.0 * width * height + 8.0 * lattice


def check_scene_memory(ctx: SpecContext, path: str, nbytes: float, what: str, remedy: str) -> None:
    memory_limit()  # a bad ACTIVESTEREO_MEMORY_LIMIT_GB is the environment's, not the scene's
    try:
        check_memory(nbytes, what, remedy)
    except ValueError as exc:
        ctx.fail(path, str(exc))


def spec_texture(ctx: SpecContext, value, path: str, kept: float = 0.0) -> np.ndarray:
    """The texture of mapping ``value``; ``kept``: bytes the scene already holds."""
    t = spec_mapping(ctx, value, path, TEXTURE_KEYS, ("type",))
    kind = t["type"]
    if kind not in primitives.TEXTURE_TYPES:
        ctx.fail(f"{path}.type", f"expected one of {', '.join(primitives.TEXTURE_TYPES)}, "
                                 f"got {short_repr(kind)}")
    scale = spec_number(ctx, t.get("scale", TEXTURE_DEFAULT_SCALE[kind]), f"{path}.scale",
                    positive=True, unit="cells across u")
    seed = spec_integer(ctx, t.get("seed", 0), f"{path}.seed", 0, 2**32 - 1)
    contrast = spec_number(ctx, t.get("contrast", 0.8), f"{path}.contrast", lo=0.0, hi=1.0)
    res = t.get("resolution", 512)
    if isinstance(res, (list, tuple)):
        if len(res) != 2:
            ctx.fail(f"{path}.resolution", f"expected an integer or [w, h], got {short_repr(res)}")
        res = [spec_integer(ctx, r, f"{path}.resolution[{i}]", 8, 8192) for i, r in enumerate(res)]
    else:
        res = spec_integer(ctx, res, f"{path}.resolution", 8, 8192)
    width, height = res if isinstance(res, list) else (res, res)
    check_scene_memory(ctx, path, kept + _texture_bytes(kind, width, height, scale),
                        f"a {width} x {height} {kind} texture at scale {scale:g}"
                        + (f" with the objects before it ({format_gib(kept)})" if kept else ""),
                        "pass a smaller texture resolution or scale")
    return primitives.procedural_texture(kind, scale=scale, seed=seed, contrast=contrast,
                                         resolution=res)


def spec_material(ctx: SpecContext, value, path: str,
                  obj: dict) -> tuple[Material | None, float | None]:
    """(the object's Material, None for a matte one; the albedo a diffuse material sets) of
    the mapping (or bare type name) ``value`` at ``path``; ``obj`` is the object's mapping."""
    types = ", ".join(MATERIAL_TYPES)
    if isinstance(value, str):
        value = {"type": value}
    if not isinstance(value, dict):
        ctx.fail(path, f"expected a material type ({types}) or a mapping with 'type', got "
                       f"{short_repr(value)}")
    kind = value.get("type")
    if kind is None:
        ctx.fail(f"{path}.type", f"missing; expected one of {types}")
    if not isinstance(kind, str) or kind not in MATERIAL_TYPES:
        ctx.fail(f"{path}.type", f"expected one of {types}, got {short_repr(kind)}")
    spec = MATERIAL_PARAMS[kind]
    spec_mapping(ctx, value, path, ("type", *spec))
    params = {}
    for key, (bounds, default, unit) in spec.items():
        if key not in value:
            if default is not None:
                params[key] = default
            continue
        if bounds == "metal":
            metal = value[key]
            if not isinstance(metal, str) or metal not in METALS:
                ctx.fail(f"{path}.{key}", f"expected one of {', '.join(METALS)}, got "
                                          f"{short_repr(metal)}")
            params[key] = metal
        else:
            params[key] = spec_number(ctx, value[key], f"{path}.{key}", lo=bounds[0], hi=bounds[1],
                                  unit=unit)
    if kind == "roughconductor":
        given = [k for k in ("eta", "k") if k in params]
        if "metal" in params and given:
            ctx.fail(f"{path}.{given[0]}", "not allowed together with 'metal'; expected a named "
                                           "metal or both eta and k")
        if len(given) == 1:
            missing = "k" if given == ["eta"] else "eta"
            ctx.fail(f"{path}.{missing}", f"missing; expected both eta and k (or a named metal), "
                                          f"got only {given[0]}")
        if not given and "metal" not in params:
            params["metal"] = "Al"
    if "texture" in obj and kind != "diffuse":
        ctx.fail(path.rsplit(".", 1)[0] + ".texture",
                 f"not allowed with material {kind}; expected a texture on a diffuse object only")
    if kind == "diffuse":
        if "albedo" in params and "albedo" in obj:
            ctx.fail(f"{path}.albedo", "given twice (also the object's albedo); expected one "
                                       "albedo")
        return None, params.get("albedo")
    if "albedo" in obj:
        ctx.fail(path.rsplit(".", 1)[0] + ".albedo",
                 f"not used by material {kind}; expected its own keys "
                 f"({', '.join(spec)}) inside 'material'")
    return Material(kind, tuple(params.items())), None

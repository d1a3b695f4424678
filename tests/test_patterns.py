"""Pattern library: sequences checked by brute-force enumeration, images against codewords."""

import hashlib
import itertools
import json
import math
from collections import Counter

import numpy as np
import pytest
from conftest import build_bars

from sim.patterns import (
    FAMILIES,
    SINGLE_SHOT_FAMILY,
    FamilyParameter,
    PatternSet,
    pattern_set,
    register_family,
    single_shot_snb,
)
from sim.patterns.codes import (
    de_bruijn,
    debruijn_separator_codes,
    gray_bitplanes,
    non_recurring_de_bruijn,
    random_bitplanes,
    snb,
    symbols_to_bitplanes,
    xor_codes,
)
from sim.patterns.decodable import DECODABLE_FAMILIES


def cyclic_words(seq, n):
    seq = list(int(s) for s in seq)
    L = len(seq)
    return [tuple(seq[(i + j) % L] for j in range(n)) for i in range(L)]


def non_recurring_words(k, n):
    return {w for w in itertools.product(range(k), repeat=n)
            if all(w[i] != w[i + 1] for i in range(n - 1))}


@pytest.mark.parametrize("k", [3, 5, 7, 11, 13])
def test_snb_properties(k):
    seq = snb(k)
    N = len(seq)
    assert N == k * (k - 1)
    assert set(seq.tolist()) == set(range(k))
    assert all(seq[i] != seq[(i + 1) % N] for i in range(N))
    pairs = Counter(cyclic_words(seq, 2))
    expected = {(a, b) for a in range(k) for b in range(k) if a != b}
    assert set(pairs) == expected and all(c == 1 for c in pairs.values())
    for c in (0, N // 2):
        assert all(seq[(c + j) % N] == seq[(c - j) % N] for j in range(N))


def test_snb_k7_matches_paper_prefix():
    prefix = [0, 1, 2, 3, 4, 5, 6, 0, 2, 4, 6, 1, 3, 5, 0, 3, 6, 2, 5, 1, 4]
    assert snb(7)[: len(prefix)].tolist() == prefix


@pytest.mark.parametrize("k,n", [(3, 4), (4, 3), (5, 3), (3, 5), (3, 2), (7, 2), (4, 4), (3, 1)])
def test_non_recurring_de_bruijn(k, n):
    seq = non_recurring_de_bruijn(k, n)
    L = len(seq)
    assert L == k * (k - 1) ** (n - 1)
    assert seq.min() >= 0 and seq.max() < k
    assert all(seq[i] != seq[(i + 1) % L] for i in range(L))
    words = cyclic_words(seq, n)
    assert len(set(words)) == L
    assert set(words) == non_recurring_words(k, n)


def test_nb_k2_degenerate():
    for n in (1, 2, 3, 5):
        seq = non_recurring_de_bruijn(2, n)
        assert sorted(seq.tolist()) == [0, 1]
        assert set(cyclic_words(seq, n)) == non_recurring_words(2, n)


@pytest.mark.parametrize("k,n", [(3, 4), (4, 3), (5, 3), (3, 5), (2, 6), (7, 2), (1, 3)])
def test_de_bruijn(k, n):
    seq = de_bruijn(k, n)
    assert len(seq) == k**n
    assert set(cyclic_words(seq, n)) == set(itertools.product(range(k), repeat=n))


@pytest.mark.parametrize("k,near", [(9, ("7", "11")), (4, ("3", "5")), (15, ("13", "17"))])
def test_snb_non_prime_names_nearest(k, near):
    with pytest.raises(ValueError) as e:
        snb(k)
    assert all(p in str(e.value) for p in near)


@pytest.mark.parametrize("k", [2, 1, 0, -3])
def test_snb_too_small(k):
    with pytest.raises(ValueError, match="3"):
        snb(k)


@pytest.mark.parametrize("call", [
    lambda: non_recurring_de_bruijn(3, 0),
    lambda: non_recurring_de_bruijn(1, 2),
    lambda: de_bruijn(3, 0),
    lambda: de_bruijn(0, 2),
    lambda: de_bruijn(2.5, 2),
    lambda: pattern_set("snb", stripe_px=0),
    lambda: pattern_set("gray", width=0),
    lambda: pattern_set("random", height=-1),
    lambda: pattern_set("nope"),
    lambda: pattern_set("snb", k=9),
    lambda: pattern_set("snb", n_planes=5),
    lambda: pattern_set("gray", n_planes=3, n_stripes=42),
    lambda: pattern_set("xor", n_stripes=10),
    lambda: single_shot_snb(band_px=0),
])
def test_bad_input_raises_value_error(call):
    with pytest.raises(ValueError):
        call()


#: the families of stripe planes (not single-shot's one image, not none's projector off)
STRIPES = [name for name, f in FAMILIES.items() if f.kind == "stripes"]
REGISTERED = ["snb", "gray", "random", "debruijn-separator", "xor", "single-shot", "none",
              "gray-complementary", "xor-02", "xor-04", "snb-complementary", "phase-shift",
              "dots"]


@pytest.mark.parametrize("family", [n for n, f in FAMILIES.items() if f.kind != "off"])
def test_too_large_pattern(family):
    with pytest.raises(ValueError, match="width"):
        pattern_set(family, width=200_000, height=100_000)


def test_bitplanes_snb7_never_uses_all_ones():
    seq = snb(7)
    planes = symbols_to_bitplanes(seq)
    assert planes.shape == (3, 42) and planes.dtype == np.uint8
    codes = [tuple(planes[:, j]) for j in range(42)]
    assert (1, 1, 1) not in codes
    assert len(set(codes)) == 7
    decoded = [4 * a + 2 * b + c for a, b, c in codes]  # MSB in plane 0
    assert decoded == seq.tolist()


@pytest.mark.parametrize("N", [2, 5, 42, 64, 100])
def test_gray_planes(N):
    planes = gray_bitplanes(N)
    assert planes.shape == (math.ceil(math.log2(N)), N)
    codes = [tuple(planes[:, j]) for j in range(N)]
    assert len(set(codes)) == N
    for j in range(N - 1):
        assert int(np.sum(planes[:, j] != planes[:, j + 1])) == 1


def test_random_planes_seeded():
    a = random_bitplanes(300, 7, seed=3)
    assert a.shape == (7, 300) and set(np.unique(a)) <= {0, 1}
    assert np.array_equal(a, random_bitplanes(300, 7, seed=3))
    assert not np.array_equal(a, random_bitplanes(300, 7, seed=4))
    assert 0.4 < a.mean() < 0.6


def test_separator_codes():
    k = 5
    codes = debruijn_separator_codes(k)
    assert len(codes) == 2 * k * k
    assert np.all(codes[1::2] == 0) and np.all(codes[0::2] >= 1)
    sym = codes[0::2] - 1
    assert set(cyclic_words(sym, 2)) == set(itertools.product(range(k), repeat=2))
    # 4-stripe windows starting at a symbol stripe are unique over one period
    win = [w for i, w in enumerate(cyclic_words(codes, 4)) if i % 2 == 0]
    assert len(set(win)) == len(win)


@pytest.mark.parametrize("k", [3, 5, 7])
def test_xor_codes(k):
    colours = xor_codes(k)
    L = len(colours)
    assert all(colours[i] != colours[(i + 1) % L] for i in range(L))
    trans = [int(colours[i] ^ colours[(i + 1) % L]) for i in range(L)]
    assert set(trans) == set(range(1, k + 1))
    # pairs of consecutive transitions: every pair over 1..k appears (once per B(2,k) copy)
    pairs = Counter(cyclic_words(trans, 2))
    assert set(pairs) == set(itertools.product(range(1, k + 1), repeat=2))
    assert len(set(pairs.values())) == 1


@pytest.mark.parametrize("family", STRIPES)
def test_pattern_images_match_codewords(family):
    ps = pattern_set(family, width=203, height=9, stripe_px=3, seed=1)
    T = ps.images.shape[0]
    assert ps.images.dtype == np.float32 and ps.images.shape[1:] == (9, 203)
    assert set(np.unique(ps.images).tolist()) <= {0.0, 1.0}
    assert np.all(ps.images == ps.images[:, :1, :])  # vertical stripes
    assert ps.codewords.shape == (math.ceil(203 / 3), T)
    for x in range(203):
        assert np.array_equal(ps.images[:, 0, x], ps.codewords[x // 3].astype(np.float32))
    if ps.sequence is not None:
        bits = T if family != "snb" else 3
        weights = 2 ** np.arange(bits - 1, -1, -1)
        codes = ps.codewords.astype(int) @ weights
        period = len(ps.sequence)
        assert np.array_equal(codes, ps.sequence[np.arange(len(codes)) % period])
    assert not ps.images.flags.writeable


def test_pattern_defaults_follow_paper():
    assert pattern_set("snb", width=64, height=2).images.shape[0] == 3
    assert pattern_set("gray", width=64, height=2).images.shape[0] == 6  # ceil(log2 42)
    assert pattern_set("random", width=64, height=2).images.shape[0] == 7
    rnd = pattern_set("random", width=4096, height=1, stripe_px=1, seed=0)
    # not tiled: 4096 stripes of 7 random bits are far from periodic with the 128 codes
    cw = rnd.codewords.astype(int) @ (2 ** np.arange(6, -1, -1))
    assert len(np.unique(cw)) == 128
    assert not any(np.array_equal(cw[:-p], cw[p:]) for p in range(1, 300))


def test_single_shot_bands():
    ps = single_shot_snb(width=120, height=13, stripe_px=2, band_px=2, k=7)
    assert ps.images.shape == (1, 13, 120)
    seq = snb(7)
    for y in range(13):
        bit = (y // 2) % 3
        for x in range(120):
            code = int(seq[(x // 2) % 42])
            assert ps.images[0, y, x] == (code >> (2 - bit)) & 1
    assert ps.codewords.shape == (60, 3)


# ---------------------------------------------------------------------------------------------
# the family registry and self-describing pattern sets
# ---------------------------------------------------------------------------------------------

def test_registry_in_paper_order_and_complete():
    assert list(FAMILIES) == REGISTERED
    assert [FAMILIES[n].label for n in ("snb", "random", "gray")] == ["SNB", "RAND", "GRAY"]
    for name, family in FAMILIES.items():
        assert family.name == name and family.description.strip() and family.label
        # a decodable set's frames follow from the projector's size: the default one's here
        ps = pattern_set(name) if name in DECODABLE_FAMILIES else pattern_set(name, width=64,
                                                                              height=2)
        if family.kind == "off":
            assert ps is None and family.default_planes == 0
            continue
        recorded = SINGLE_SHOT_FAMILY if name == "single-shot" else name
        assert ps.family == recorded and ps.n_frames == family.default_planes
        assert set(ps.parameters) == {"width", "height", "stripe_px", *family.parameter_names}
        for p in family.parameters:
            assert p.help and p.cli_flag.startswith("--")


def test_single_shot_is_a_family_that_builds_the_one_image_set():
    via_family = pattern_set("single-shot", width=128, height=12, stripe_px=2, band_px=3, k=5)
    direct = single_shot_snb(width=128, height=12, stripe_px=2, band_px=3, k=5)
    assert via_family.to_dict() == direct.to_dict()
    assert via_family.images.tobytes() == direct.images.tobytes()
    with pytest.raises(ValueError, match="single-shot takes"):
        pattern_set("single-shot", n_planes=3)


def test_unknown_family_lists_choices():
    with pytest.raises(ValueError) as e:
        pattern_set("nope")
    assert all(name in str(e.value) for name in FAMILIES)


@pytest.mark.parametrize("family,kwargs,needle", [
    ("xor", {"n_stripes": 10}, "gray, random"),
    ("random", {"k": 5}, "snb"),
    ("snb", {"levels": 2}, "no registered family takes levels"),
])
def test_parameter_the_family_does_not_take(family, kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        pattern_set(family, width=64, height=2, **kwargs)


def test_seed_is_ignored_by_unseeded_families():
    a = pattern_set("snb", width=64, height=2, seed=5)
    b = pattern_set("snb", width=64, height=2)
    assert a.images.tobytes() == b.images.tobytes() and "seed" not in a.parameters
    assert pattern_set("random", width=64, height=2, seed=5).parameters["seed"] == 5


ROUND_TRIP = [(f, {}) for f in FAMILIES if FAMILIES[f].kind != "off"] + [
    ("snb", dict(width=203, height=9, stripe_px=3, k=5)),
    ("gray", dict(width=300, height=3, n_stripes=10, stripe_px=2)),
    ("gray", dict(width=300, height=3, n_planes=5)),
    ("random", dict(width=300, height=3, seed=4, n_stripes=6, n_planes=4)),
    ("random", dict(width=77, height=5, stripe_px=7, seed=9)),
    ("debruijn-separator", dict(width=400, height=2, k=3)),
    ("xor", dict(width=400, height=2, k=5, stripe_px=1)),
]


def assert_same_set(a: PatternSet, b: PatternSet):
    assert a.family == b.family and a.stripe_px == b.stripe_px
    assert a.images.dtype == b.images.dtype and a.images.shape == b.images.shape
    assert a.images.tobytes() == b.images.tobytes()
    assert a.codewords.tobytes() == b.codewords.tobytes()
    assert (a.sequence is None) == (b.sequence is None)
    if a.sequence is not None:
        assert a.sequence.dtype == b.sequence.dtype
        assert np.array_equal(a.sequence, b.sequence)
    assert a.params == b.params and a.parameters == b.parameters


@pytest.mark.parametrize("family,kwargs", ROUND_TRIP)
def test_to_dict_from_dict_round_trip(family, kwargs):
    ps = pattern_set(family, **kwargs)
    record = json.loads(json.dumps(ps.to_dict()))  # JSON-able
    assert record["family"] == (SINGLE_SHOT_FAMILY if family == "single-shot" else family)
    assert record["n_patterns"] == ps.n_frames and record["shape"] == list(ps.images.shape)
    assert record["stripe_px"] == ps.stripe_px and record["params"] == ps.params
    for name, value in kwargs.items():
        assert record["parameters"][name] == value
    if ps.sequence is None:
        assert record["sequence"] is None
    else:
        assert record["sequence"] == ps.sequence.tolist()
    assert_same_set(PatternSet.from_dict(record), ps)


@pytest.mark.parametrize("kwargs", [{}, dict(width=333, height=17, stripe_px=3, band_px=3, k=5)])
def test_single_shot_round_trip(kwargs):
    ps = single_shot_snb(**kwargs)
    record = json.loads(json.dumps(ps.to_dict()))
    assert record["family"] == SINGLE_SHOT_FAMILY and record["n_patterns"] == 1
    assert_same_set(PatternSet.from_dict(record), ps)


def test_sha256_is_the_hash_of_the_images():
    ps = pattern_set("gray", width=50, height=3)
    a = np.ascontiguousarray(ps.images)
    digest = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
    digest.update(a.tobytes())
    assert ps.to_dict()["sha256"] == digest.hexdigest()


@pytest.mark.parametrize("record,needle", [
    ({"family": "snb"}, "parameters"),
    ([1, 2], "to_dict"),
    ({"family": "nope", "parameters": {}}, "snb, gray"),
    ({"family": SINGLE_SHOT_FAMILY, "parameters": {"seed": 1}}, "seed"),
])
def test_from_dict_bad_records(record, needle):
    with pytest.raises(ValueError, match=needle):
        PatternSet.from_dict(record)


def test_from_dict_rejects_a_changed_set():
    record = pattern_set("snb", width=64, height=2).to_dict()
    record["parameters"]["k"] = 5
    with pytest.raises(ValueError, match="sha256"):
        PatternSet.from_dict(record)


def test_register_family_works_in_pattern_set(toy_family):
    assert list(FAMILIES)[-1] == "toy-bars"
    ps = pattern_set("toy-bars", width=16, height=2, stripe_px=2, phase=1)
    assert ps.n_frames == toy_family.default_planes
    assert ps.images[0, 0].tolist() == [1, 1, 0, 0] * 4
    assert ps.params["phase"] == 1 and ps.params["period_stripes"] == 2
    assert_same_set(PatternSet.from_dict(json.loads(json.dumps(ps.to_dict()))), ps)
    with pytest.raises(ValueError, match="phase"):
        pattern_set("toy-bars", width=16, height=2, phase=-1)
    with pytest.raises(ValueError, match="toy-bars"):
        pattern_set("snb", phase=1)


def test_registration_is_cleaned_up():
    assert "toy-bars" not in FAMILIES


@pytest.mark.parametrize("name,needle", [("snb", "taken"), ("single-shot", "taken"),
                                         ("snb-single-shot", "taken"),
                                         ("Bad Name", "lower-case"), ("", "lower-case")])
def test_register_family_bad_names(name, needle):
    with pytest.raises(ValueError, match=needle):
        register_family(name, build_bars, description="x", default_planes=1)
    assert list(FAMILIES) == REGISTERED


def test_register_family_bad_declarations():
    with pytest.raises(ValueError, match="common"):
        FamilyParameter("width", 1, "x")
    with pytest.raises(ValueError, match="--planes"):
        register_family("toy-x", build_bars, description="x", default_planes=1,
                        parameters=(FamilyParameter("n_planes", None, "x"),))
    with pytest.raises(ValueError, match="description"):
        register_family("toy-x", build_bars, description=" ", default_planes=1)
    assert "toy-x" not in FAMILIES


def test_bad_builder_result_is_a_value_error():
    register_family("toy-broken", lambda **kw: np.zeros((1, 2)), description="broken",
                    default_planes=1)
    try:
        with pytest.raises(ValueError, match="StripeBits"):
            pattern_set("toy-broken", width=8, height=1)
    finally:
        FAMILIES.pop("toy-broken", None)


# ------------------------------------------------------------------ sizes refused before work


@pytest.mark.parametrize("family,kwargs,needle", [
    ("gray", {"n_planes": 40}, r"n_planes \(--planes\) of gray must be <= 22, got 40"),
    ("gray", {"n_stripes": 10**11}, r"n_stripes \(--n-stripes\) of gray must be <= 4194304"),
    ("gray", {"k": 10**6}, r"k \(--k\) of gray must be <= 2048"),
    ("random", {"n_stripes": 10**11}, r"n_stripes \(--n-stripes\) of random must be <= 4194304"),
    ("random", {"n_planes": 10**6}, r"a pattern of 1000000 x 768 x 1024 float32 needs 2929\.69 "
                                    r"GiB, more than the "),
    ("snb", {"k": 2**61 - 1}, r"k \(--k\) of snb must be <= 2048"),  # a prime
    ("xor", {"k": 5000}, r"k \(--k\) of xor must be <= 2048"),
    ("debruijn-separator", {"k": 5000}, r"k \(--k\) of debruijn-separator must be <= 2048"),
])
def test_sizes_beyond_the_limits_are_refused_before_allocating(family, kwargs, needle,
                                                               monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)
    with pytest.raises(ValueError, match=needle):
        pattern_set(family, **kwargs)


def test_the_largest_allowed_values_still_build():
    assert pattern_set("gray", width=64, height=1, n_planes=22).n_frames == 22


def test_codings_refuse_long_sequences():
    with pytest.raises(ValueError, match="4194304"):
        gray_bitplanes(2**40)
    with pytest.raises(ValueError, match="4194304"):
        random_bitplanes(10**11, 7, 0)
    with pytest.raises(ValueError, match=r"SNB\(2, 2305843009213693951\) would have"):
        snb(2**61 - 1)  # refused before its (slow) primality test


def test_memory_limit_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.001")  # 1 MiB
    with pytest.raises(ValueError, match=r"a pattern of 3 x 768 x 1024 float32 needs 9\.00 MiB, "
                       r"more than the 1\.02 MiB allowed; .*ACTIVESTEREO_MEMORY_LIMIT_GB"):
        pattern_set("snb")
    assert pattern_set("snb", width=64, height=8).n_frames == 3
    for bad in ("lots", "0", "-1", "nan"):
        monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", bad)
        with pytest.raises(ValueError, match="ACTIVESTEREO_MEMORY_LIMIT_GB must be a number"):
            pattern_set("snb", width=64, height=8)


def test_family_parameter_maximum_is_checked():
    with pytest.raises(ValueError, match="above its maximum"):
        FamilyParameter("levels", 9, "x", maximum=8)
    with pytest.raises(ValueError, match="maximum of parameter levels"):
        FamilyParameter("levels", None, "x", maximum=0)


def test_a_stripe_wider_than_the_projector_is_refused():
    with pytest.raises(ValueError, match="wider than the 64-px projector image.*at most 64"):
        pattern_set("snb", width=64, height=8, stripe_px=65)
    assert pattern_set("gray", width=64, height=8, stripe_px=64).images.shape[2] == 64

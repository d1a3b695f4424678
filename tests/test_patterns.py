"""Pattern library: sequences checked by brute-force enumeration, images against codewords."""

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from sim.patterns import (
    FAMILIES,
    de_bruijn,
    debruijn_separator_codes,
    gray_bitplanes,
    non_recurring_de_bruijn,
    pattern_set,
    random_bitplanes,
    single_shot_snb,
    snb,
    symbols_to_bitplanes,
    xor_codes,
)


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


@pytest.mark.parametrize("family", FAMILIES)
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


@pytest.mark.parametrize("family", FAMILIES)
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

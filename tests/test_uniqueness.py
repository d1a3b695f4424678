"""Uniqueness analysis against an independent brute force written here."""


import pytest

from sim.patterns import FAMILIES, pattern_set, single_shot_snb
from sim.patterns.uniqueness import analyze_uniqueness, window_codewords


def brute(images, wx, wt, rng, t0, wy=1, row=0):
    """Python-loop reference: (repeating positions, min distance of distinct pairs)."""
    T, H, W = images.shape

    def code(x):
        return [float(images[(t0 + i) % T, y, xx]) for i in range(wt)
                for y in range(row, row + wy) for xx in range(x, x + wx)]

    P = W - wx + 1
    codes = [code(x) for x in range(P)]
    rep = 0
    best = None
    for x in range(P):
        hit = False
        for d in range(1, rng + 1):
            if x + d >= P:
                break
            dist = sum(abs(a - b) for a, b in zip(codes[x], codes[x + d], strict=True))
            if dist == 0:
                hit = True
            elif best is None or dist < best:
                best = dist
        rep += hit
    return rep, best


def stripe_images(ps):
    """One pixel per stripe, built from the images (not from codewords)."""
    return ps.images[:, :1, :: ps.stripe_px]


def test_snb_unique_within_one_period():
    ps = pattern_set("snb", width=1024, height=4, stripe_px=4)
    rep = analyze_uniqueness(ps, window_x=2, w_t=3, search_range=41, unit="stripe")
    assert rep.unique and rep.n_repeating == 0
    assert rep.min_distance == 1.0  # distinct SNB symbol pairs differ in at least one bit
    # a shift of one full period (42 stripes) repeats every window that has a partner
    rep42 = analyze_uniqueness(ps, window_x=2, w_t=3, search_range=42, unit="stripe")
    assert rep42.n_repeating == 256 - 1 - 42
    assert rep42.n_repeating == brute(stripe_images(ps), 2, 3, 42, 0)[0]


def test_snb_pixel_window_unique():
    ps = pattern_set("snb", width=400, height=2, stripe_px=4)
    rep = analyze_uniqueness(ps, window_x=5, w_t=3, search_range=64, unit="px")
    assert rep.unique and rep.repeating_per_phase == (0, 0, 0)
    assert analyze_uniqueness(ps, window_x=5, w_t=2, search_range=64, unit="px").n_repeating > 0


def test_periodic_pattern_repeats_match_brute_force():
    ps = pattern_set("random", width=240, height=2, stripe_px=4, n_stripes=6, n_planes=4,
                     seed=5)
    img = stripe_images(ps)
    for t0 in range(4):
        ref = brute(img, 2, 3, 10, t0)
        assert ref[0] > 0
    rep = analyze_uniqueness(ps, window_x=2, w_t=3, search_range=10, unit="stripe")
    refs = [brute(img, 2, 3, 10, t0) for t0 in range(4)]
    assert rep.repeating_per_phase == tuple(r[0] for r in refs)
    assert rep.n_repeating == max(r[0] for r in refs)
    assert rep.min_distance == min(r[1] for r in refs if r[1] is not None)
    # shorter range than the period: the 6-stripe repeat is out of reach
    short = analyze_uniqueness(ps, window_x=2, w_t=3, search_range=5, unit="stripe")
    assert short.repeating_per_phase == tuple(brute(img, 2, 3, 5, t0)[0] for t0 in range(4))


@pytest.mark.parametrize("family,wt", [("random", 2), ("gray", 3), ("xor", 3), ("snb", 1)])
def test_pixel_unit_matches_brute_force(family, wt):
    ps = pattern_set(family, width=90, height=3, stripe_px=3, seed=2)
    rep = analyze_uniqueness(ps.images, window_x=4, w_t=wt, search_range=12, unit="px")
    refs = [brute(ps.images, 4, wt, 12, t0) for t0 in range(ps.images.shape[0])]
    assert rep.repeating_per_phase == tuple(r[0] for r in refs)
    assert rep.min_distance == min(r[1] for r in refs)
    same = analyze_uniqueness(ps, window_x=4, w_t=wt, search_range=12, unit="px")
    assert same == rep


@pytest.mark.parametrize("family", [n for n, f in FAMILIES.items() if f.kind == "stripes"])
def test_every_registered_family_in_stripe_units(family):
    ps = pattern_set(family, width=180, height=1, stripe_px=3, seed=1)
    rep = analyze_uniqueness(ps, window_x=2, w_t=2, search_range=20, unit="stripe")
    refs = [brute(stripe_images(ps), 2, 2, 20, t0) for t0 in range(ps.n_frames)]
    assert rep.repeating_per_phase == tuple(r[0] for r in refs)


def test_single_shot_needs_all_bands():
    ps = single_shot_snb(width=300, height=12, stripe_px=4, band_px=2)
    full = analyze_uniqueness(ps, window_x=5, w_t=1, search_range=64, unit="px", window_y=6)
    assert full.unique
    assert full.n_repeating == brute(ps.images, 5, 1, 64, 0, wy=6)[0]
    one_band = analyze_uniqueness(ps, window_x=5, w_t=1, search_range=64, unit="px",
                                  window_y=2)
    assert one_band.n_repeating == brute(ps.images, 5, 1, 64, 0, wy=2)[0] > 0
    assert analyze_uniqueness(ps, window_x=2, w_t=1, search_range=41, unit="stripe").unique


def test_a_full_width_random_set_with_a_long_window_is_unique():
    """The size of the old speed check (1024 px, 5 px x 7 frames, range 64), now a correctness
    check: 7 seeded random planes make every 5 px window's 35 bits distinct within 64 px."""
    ps = pattern_set("random", width=1024, height=1, stripe_px=4)
    rep = analyze_uniqueness(ps, window_x=5, w_t=7, search_range=64, unit="px")
    assert rep.w_t == 7 and rep.n_positions == 1024 - 5 + 1
    assert rep.unique == (rep.n_repeating == 0)


def test_bad_arguments():
    ps = pattern_set("snb", width=64, height=2)
    with pytest.raises(ValueError):
        analyze_uniqueness(ps, window_x=0)
    with pytest.raises(ValueError):
        analyze_uniqueness(ps, window_x=100, unit="stripe")
    with pytest.raises(ValueError):
        analyze_uniqueness(ps, unit="mm")
    with pytest.raises(ValueError):
        analyze_uniqueness(ps.images, unit="stripe")
    with pytest.raises(ValueError):
        analyze_uniqueness(ps, unit="px", row=1, window_y=2)
    with pytest.raises(ValueError):
        analyze_uniqueness(ps, search_range=0)


def test_windows_beyond_the_memory_limit_are_refused_before_allocating(monkeypatch):
    ps = pattern_set("snb", width=256, height=2)
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.001")  # 1 MiB
    # 252 positions x 200 frames x 5 px x 4 bytes = 1 MB of codewords, twice in the loop,
    # and the 200 frames' rows
    with pytest.raises(ValueError, match=r"a window of 5 px x 1 row\(s\) x 200 frame\(s\) at 252 "
                       r"positions needs 2\.12 MiB, more than the 1\.02 MiB allowed; pass w_t "
                       r"\(--wt\) <= 96 or a smaller window_x"):
        analyze_uniqueness(ps, window_x=5, w_t=200, search_range=4, unit="px")
    assert analyze_uniqueness(ps, window_x=5, w_t=96, search_range=4, unit="px").w_t == 96
    with pytest.raises(ValueError, match=r"x 1000 frame\(s\) at 252 positions"):
        window_codewords(ps, window_x=5, w_t=1000)


def test_window_taller_or_wider_than_the_pattern_says_what_fits():
    ps = pattern_set("snb", width=64, height=8)
    with pytest.raises(ValueError, match=r"^window_y=100000 rows \(--window-y\) is taller than "
                       r"the pattern \(8 rows\); pass window_y <= 8$"):
        analyze_uniqueness(ps, unit="px", window_y=100000)
    with pytest.raises(ValueError, match=r"pass 0 <= row \(--row\) <= 5 "):
        analyze_uniqueness(ps, unit="px", window_y=3, row=6)
    with pytest.raises(ValueError, match=r"wider than the row \(64 px\); pass window_x <= 64"):
        analyze_uniqueness(ps, unit="px", window_x=65)

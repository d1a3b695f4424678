"""Semi-global matching and scanline DP: brute-force references and error against WTA."""

import numpy as np
import pytest
from test_stereo_local import planar_pair, projected_stack, reference_costs

from stereo import block_match, scanline_dp, sgm


def noisy_flat_pair(seed, h=48, w=64, density=0.06, noise=3.0):
    """Large uniform regions with sparse texture spots, independent noise in each view;
    disparity 5 on the left half, 11 on the right half."""
    rng = np.random.default_rng(seed)
    big = np.full((h, w + 24), 128.0)
    spots = rng.random(big.shape) < density
    big[spots] += rng.normal(0, 50, spots.sum())
    disp = np.where(np.arange(w)[None, :] < w // 2, 5, 11) * np.ones((h, 1), int)
    xs = np.arange(w)
    left = np.stack([big[y, 24 + xs - disp[y]] for y in range(h)])
    right = big[:, 24:]
    left = left + rng.normal(0, noise, left.shape)
    right = right + rng.normal(0, noise, right.shape)
    return [(np.clip(v, 0, 255) / 255).astype(np.float32) for v in (left, right)] + [disp]


def bad_rate(d, gt):
    m = np.isfinite(d)
    m[:, :20] = False
    return np.mean(~(np.abs(d[m] - gt[m]) <= 1))


# ---------------------------------------------------------------------------------------------
# Brute-force references
# ---------------------------------------------------------------------------------------------

DIRECTIONS = {4: [(1, 0), (-1, 0), (0, 1), (0, -1)],
              5: [(1, 0), (-1, 0), (1, 1), (0, 1), (-1, 1)],
              8: [(1, 0), (-1, 0), (1, 1), (0, 1), (-1, 1), (1, -1), (0, -1), (-1, -1)]}


def reference_sgm_sum(costs, paths, p1, p2):
    """S(y, x, d) = sum over directions (dx, dy) of the SGM recursion (inf = no cost)."""
    h, w, n_d = costs.shape
    valid = np.isfinite(costs).any(axis=2)
    c = np.where(np.isfinite(costs), costs, 1e30)
    total = np.zeros_like(c)
    for dx, dy in DIRECTIONS[paths]:
        lr = np.zeros_like(c)
        ys = range(h) if dy >= 0 else range(h - 1, -1, -1)
        xs = list(range(w)) if dx >= 0 else list(range(w - 1, -1, -1))
        for y in ys:
            for x in xs:
                if not valid[y, x]:
                    continue
                py, px = y - dy, x - dx
                if not (0 <= py < h and 0 <= px < w and valid[py, px]):
                    lr[y, x] = c[y, x]
                    continue
                prev = lr[py, px]
                m = prev.min()
                nb = np.minimum(np.r_[np.inf, prev[:-1]], np.r_[prev[1:], np.inf]) + p1
                lr[y, x] = c[y, x] + np.minimum(np.minimum(prev, nb), m + p2) - m
        total += lr
    return total, valid


def reference_dp_energy(costs_row, labels, model, lam, trunc):
    """Energy of a labelling of one row (labels = d index, -1 = not in the row's DP)."""
    xs = np.nonzero(labels >= 0)[0]
    e = sum(costs_row[x, labels[x]] for x in xs)
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        delta = abs(int(labels[b]) - int(labels[a]))
        e += lam * (delta != 0) if model == "potts" else lam * min(delta, trunc)
    return e


def reference_dp_min(costs_row, xs, model, lam, trunc):
    """Minimum energy over labellings of the columns xs (Viterbi, float64)."""
    n_d = costs_row.shape[1]
    k = np.arange(n_d)
    delta = np.abs(k[:, None] - k[None, :])
    v = lam * (delta != 0) if model == "potts" else lam * np.minimum(delta, trunc)
    acc = costs_row[xs[0]].copy()
    for x in xs[1:]:
        acc = costs_row[x] + (acc[None, :] + v).min(axis=1)
    return acc.min()


@pytest.mark.parametrize("paths", [4, 5, 8])
def test_sgm_minimises_brute_force_path_sums(paths):
    left, right, _ = planar_pair(11, h=14, w=24)
    p1, p2 = 40.0, 300.0
    ref = reference_costs(left, right, 0, 6, 3, 3, "sad")
    total, valid = reference_sgm_sum(ref, paths, p1, p2)
    got = sgm(left[0], right[0], 6, (3, 3), paths=paths, P1=p1, P2=p2, lr_check=False,
              subpixel=False)
    assert np.array_equal(np.isfinite(got), valid)
    ys, xs = np.nonzero(valid)
    chosen = total[ys, xs, got[ys, xs].astype(int)]
    np.testing.assert_array_equal(chosen, total[ys, xs].min(axis=1))  # exact integers
    # and the smoothness matters: plain WTA picks other disparities somewhere
    wta = block_match(left[0], right[0], 6, (3, 3), lr_check=False, subpixel=False)
    assert np.sum(wta != got) > 0


@pytest.mark.parametrize("model,trunc,max_disp", [
    ("potts", None, 9),
    ("l1", 1.0, 9), ("l1", 2.5, 9), ("l1", 3.0, 9), ("l1", 4.0, 9),  # the one-pass step
    ("l1", 6.0, 13),  # the shifted-window form
    ("l1", None, 21)])  # the lower envelope
def test_dp_reaches_the_brute_force_minimum(model, trunc, max_disp):
    left, right, _ = planar_pair(12, h=10, w=40)
    lam = 60.0
    ref = reference_costs(left, right, 1, max_disp, 3, 3, "sad")
    got = scanline_dp(left[0], right[0], max_disp, (3, 3), min_disp=1, smoothness=model,
                      lam=lam, trunc=trunc, lr_check=False, subpixel=False)
    c = np.where(np.isfinite(ref), ref, 1e30)
    for y in range(1, 9):
        labels = np.where(np.isfinite(got[y]), got[y] - 1, -1).astype(int)
        xs = np.nonzero(labels >= 0)[0]
        assert xs.tolist() == list(range(2, 39))  # x >= rx + min_disp, x < w - rx
        t = np.inf if trunc is None else trunc
        e = reference_dp_energy(c[y], labels, model, lam, t)
        assert e == reference_dp_min(c[y], xs, model, lam, t)


@pytest.mark.parametrize("cost", ["sad", "ssd", "census"])
def test_sgm_without_penalties_is_wta(cost):
    left, right, _ = planar_pair(13)
    for lr in (False, True):
        a = sgm(left[0], right[0], 16, (5, 3), cost=cost, P1=0, P2=0, lr_check=lr,
                subpixel=False)
        b = block_match(left[0], right[0], 16, (5, 3), cost=cost, lr_check=lr,
                        subpixel=False)
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("model", ["potts", "l1"])
def test_dp_without_smoothness_is_wta(model):
    left, right, _ = planar_pair(14)
    for lr in (False, True):
        a = scanline_dp(left[0], right[0], 16, (5, 5), smoothness=model, lam=0, lr_check=lr,
                        subpixel=False)
        b = block_match(left[0], right[0], 16, (5, 5), lr_check=lr, subpixel=False)
        np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------------------------------
# Error against winner-take-all
# ---------------------------------------------------------------------------------------------

def test_sgm_and_dp_beat_wta_on_flat_noisy_regions():
    left, right, gt = noisy_flat_pair(0)
    wta = bad_rate(block_match(left, right, 16, (5, 5), lr_check=False), gt)
    assert wta > 0.15
    for paths in (4, 5, 8):
        assert bad_rate(sgm(left, right, 16, (5, 5), paths=paths, lr_check=False), gt) \
            < 0.3 * wta
    for model in ("potts", "l1"):
        assert bad_rate(scanline_dp(left, right, 16, (5, 5), smoothness=model,
                                    lr_check=False), gt) < 0.4 * wta


def test_spacetime_sgm_uses_every_frame():
    left, right, d = projected_stack(8)
    one = sgm(left[0], right[0], 24, (3, 3), lr_check=False)
    st = sgm(left, right, 24, (3, 3), lr_check=False)
    cols = np.s_[1:-1, 26:-1]
    assert np.mean(~(np.abs(st[cols] - d) <= 0.5)) < 0.02
    rms = [np.sqrt(np.mean((m[cols] - d) ** 2)) for m in (st, one)]
    assert rms[0] < 0.5 * rms[1]  # eight frames pin the sub-pixel disparity down better
    np.testing.assert_array_equal(sgm(left, right, 24, (3, 3, 8)), sgm(left, right, 24, (3, 3)))


def test_sgm_lr_check_and_subpixel():
    left, right, gt = planar_pair(15)
    d = sgm(left[0], right[0], 16, (5, 5))
    d_no = sgm(left[0], right[0], 16, (5, 5), lr_check=False)
    assert np.isfinite(d).sum() < np.isfinite(d_no).sum()
    ok = np.isfinite(d)
    assert not np.all(d[ok] == np.rint(d[ok]))  # refined
    ok[:, :20] = False
    assert np.mean(np.abs(d[ok] - gt[ok]) < 1) > 0.9


_SGM_BYTES = """
import hashlib
import numpy as np
from stereo import block_match, sgm
rng = np.random.default_rng(0)
base = rng.random((60, 136)).astype(np.float32)
left = base[:, 20:116].copy()
right = np.clip(base[:, 27:123] + 0.02 * rng.standard_normal((60, 96)).astype(np.float32), 0, 1)
h = hashlib.sha256()
for paths in (4, 5, 8):
    h.update(sgm(left, right, 24, (5, 5), paths=paths).tobytes())
for cost in ("ssd", "zncc"):  # float sums of non-integer grey levels
    h.update(block_match(left, right, 24, (5, 5), cost=cost).tobytes())
print(h.hexdigest())
"""


def test_engines_give_the_same_bytes_compiled_fresh_and_from_numba_cache(tmp_path):
    """The first run compiles the kernels, the second loads them from numba's cache: with
    reassociating fastmath the two summed SGM's path costs, and the SSD and ZNCC window sums
    of non-integer images, in different orders."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path),
           "PYTHONPATH": os.pathsep.join(sys.path)}
    runs = [subprocess.run([sys.executable, "-c", _SGM_BYTES], capture_output=True, text=True,
                           env=env, check=True).stdout.strip() for _ in range(2)]
    assert len(runs[0]) == 64 and runs[0] == runs[1]


def test_dp_argmin_keeps_the_last_of_equal_minima():
    """The vectorised argmin of the DP step finds what the scan `if v[j] <= m` finds (ties:
    the larger j, the smaller disparity), on arrays full of ties and of every length."""
    from stereo.dp import _argmin_last

    rng = np.random.default_rng(5)
    for n in list(range(1, 20)) + [63, 64, 65, 130]:
        for _ in range(20):
            v = rng.integers(0, 4, n).astype(np.float32)
            m, am = v[0], 0
            for j in range(1, n):
                if v[j] <= m:
                    m, am = v[j], j
            assert _argmin_last(v, n) == (m, am)


@pytest.mark.parametrize("name", ["_acc_sad", "_acc_ssd", "_acc_prod", "_acc_census"])
def test_cost_kernels_read_the_right_row_without_gathers(name):
    """A pixel cost reads the padded right row at x + j, contiguous in j. With a signed
    index numba checks each element for a negative (wrap-around) index, and LLVM vectorised
    that as a gather per 16 costs: the column sums slid 7x slower (19 against 2.7 ms on
    Motorcycle). Compiled afresh (numba does not show the machine code of cached kernels)."""
    import re

    from numba import njit

    from stereo import costs
    from stereo.numba_policy import FASTMATH

    kernel = njit(fastmath=FASTMATH)(getattr(costs, name).py_func)
    kind = np.uint64 if name == "_acc_census" else np.float32
    dst = np.zeros((8, 16), np.float32)
    row, right = np.zeros(8, kind), np.zeros(8 + 15, kind)
    for sub in (False, True):
        kernel(dst, row, right, row, right, sub, 0, 8)
    for asm in kernel.inspect_asm().values():
        assert not re.search(r"\bv(p)?gather", asm), f"{name} gathers its loads"

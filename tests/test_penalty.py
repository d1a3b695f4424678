"""Penalty model (Fig. 7) against brute-force alphabet/plane counts, and the plot writer."""

import csv
import math

import cv2
import numpy as np
import pytest

from experiments.paper.penalty_plot import write_penalty_plot
from sim.patterns.penalty import CODINGS, alphabet_size, exponents, penalty

RAYS = list(range(2, 300)) + [1000, 4096, 10007]


def smallest(pred):
    k = 2
    while not pred(k):
        k += 1
    return k


def planes(symbols):
    return smallest(lambda b: 2**b >= symbols) if symbols > 2 else 1


def test_gray_exponent_is_bits_of_N():
    w_x, w_y, w_t = exponents("gray", RAYS)
    assert np.all(w_x == 0) and np.all(w_y == 0)
    assert w_t.tolist() == [planes(N) for N in RAYS]


def test_nb_alphabet_and_planes():
    k = alphabet_size("nb", RAYS)
    assert k.tolist() == [smallest(lambda q, N=N: q * (q - 1) >= N) for N in RAYS]
    w_x, _, w_t = exponents("nb", RAYS)
    assert np.all(w_x == 2)
    assert w_t.tolist() == [planes(int(q)) for q in k]
    # the paper's reduction: 42 rays -> SNB(2,7), 3 bit planes
    assert alphabet_size("nb", 42) == 7 and exponents("nb", 42)[2] == 3


@pytest.mark.parametrize("coding,wx", [("xor", 3), ("debruijn-separator", 4)])
def test_prior_work_exponents(coding, wx):
    k = alphabet_size(coding, RAYS)
    assert k.tolist() == [smallest(lambda q, N=N: q * q >= N) for N in RAYS]
    w_x, _, w_t = exponents(coding, RAYS)
    assert np.all(w_x == wx)
    assert w_t.tolist() == [planes(int(q)) for q in k]
    reserved = exponents(coding, RAYS, reserve_code=True)[2]
    assert reserved.tolist() == [planes(int(q) + 1) for q in k]


def test_continuous_forms():
    N = np.array([6.0, 42.0, 1000.0])
    k = alphabet_size("nb", N, continuous=True)
    assert np.allclose(k * (k - 1), N)
    assert np.allclose(exponents("nb", N, continuous=True)[2], np.log2(k))
    assert np.allclose(exponents("xor", N, continuous=True)[2], 0.5 * np.log2(N))
    k3 = alphabet_size("nb", N, n=3, continuous=True)
    assert np.allclose(k3 * (k3 - 1) ** 2, N)


def test_penalty_is_product_of_axis_penalties():
    N = np.array([10, 42, 500])
    for coding in CODINGS:
        w_x, w_y, w_t = exponents(coding, N)
        got = penalty(coding, N, p_x=1.3, p_y=7.0, p_t=1.05)
        assert np.allclose(got, 1.3**w_x * 1.05**w_t)


def test_proposed_least_for_most_N():
    N = np.arange(21, 5000)
    for continuous in (False, True):
        nb = penalty("nb", N, continuous=continuous)
        for other in ("gray", "xor", "debruijn-separator"):
            assert np.all(nb <= penalty(other, N, continuous=continuous) + 1e-12)
    # ... but not for tiny N, where the Gray code's single stripe wins
    assert penalty("gray", 4) < penalty("nb", 4)


def test_bad_input(tmp_path):
    with pytest.raises(ValueError):
        penalty("hamming", 10)
    with pytest.raises(ValueError):
        penalty("nb", 1)
    with pytest.raises(ValueError):
        penalty("nb", 10, p_t=0)
    with pytest.raises(ValueError):
        write_penalty_plot(tmp_path / "unused-penalty", n_max=1)
    assert not (tmp_path / "unused-penalty").exists()


def test_write_penalty_plot(tmp_path):
    paths = write_penalty_plot(tmp_path / "pen", n_max=128)
    img = cv2.imread(str(paths["png"]))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 300
    assert img.std() > 10  # not blank
    with open(paths["csv"]) as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["N"]) for r in rows] == list(range(2, 129))
    for coding in CODINGS:
        got = np.array([float(r[f"{coding}_penalty"]) for r in rows])
        assert np.allclose(got, penalty(coding, np.arange(2, 129)), atol=1e-6)
    assert math.isclose(float(rows[40]["nb_penalty"]), 1.1**2 * 1.1**3, rel_tol=1e-6)  # N=42

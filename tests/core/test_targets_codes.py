"""The 12-bit ring code (api-v1 "Coded targets")."""

import numpy as np
import pytest

from sheetgauge.core.targets.codes import (
    bits_value,
    bright_runs,
    canonical_code,
    code_bits,
    is_valid_code,
    rotate_bits,
    sector_index,
    valid_codes,
)


def test_bits_round_trip_every_value():
    for v in range(4096):
        assert bits_value(code_bits(v)) == v


def test_bit_order_is_msb_first_from_sector_0():
    # b0 is the most significant bit: value 2**11 is sector 0 alone
    assert code_bits(2048) == (True,) + (False,) * 11
    assert code_bits(1) == (False,) * 11 + (True,)


def test_canonical_code_is_the_smallest_rotation_and_rotation_invariant():
    rng = np.random.default_rng(3)
    for v in rng.integers(1, 4095, 200):
        b = code_bits(int(v))
        c = canonical_code(b)
        vals = [bits_value(rotate_bits(b, s)) for s in range(12)]
        assert c == min(vals)
        for s in range(12):
            assert canonical_code(rotate_bits(b, s)) == c


def test_valid_codes_need_two_bright_runs_and_canonical_form():
    v = valid_codes()
    # 352 binary necklaces of length 12, minus all-dark, all-bright and the 11 single runs
    assert len(v) == 339
    assert v == sorted(v)
    assert 0 not in v and 4095 not in v
    for c in v:
        assert canonical_code(c) == c and bright_runs(c) >= 2
    assert not is_valid_code(7)  # one run of three sectors
    assert is_valid_code(5)  # 000000000101: two runs
    assert not is_valid_code(10)  # 000000001010 is a rotation of 5, not canonical
    assert not is_valid_code(-1) and not is_valid_code(5000) and not is_valid_code("x")


def test_bright_runs_are_circular():
    assert bright_runs(0b100000000001) == 1  # wraps around from b11 to b0
    assert bright_runs(0b101010101010) == 6
    assert bright_runs(4095) == 1 and bright_runs(0) == 0


def test_sector_index_runs_from_plus_x_toward_plus_y():
    a = np.radians([0.0, 15.0, 29.99, 30.0, 95.0, 359.9, -1.0])
    assert sector_index(a).tolist() == [0, 0, 0, 1, 3, 11, 11]


def test_code_bits_rejects_out_of_range():
    with pytest.raises(ValueError):
        code_bits(4096)

"""Scalar and array checks: NumPy numbers are numbers, bools are not, huge and odd values refused."""

import numpy as np
import pytest

from contactlearn.checks import count, non_negative, positive, positive_int, real_array


@pytest.mark.parametrize("value", [8, 8.0, np.int64(8), np.int32(8), np.uint8(8), np.float64(8.0)])
def test_numpy_and_python_integers_are_integers(value):
    assert positive_int("window", value) == 8 and type(positive_int("window", value)) is int


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (True, "got True"),
        (np.bool_(True), "got np.True_"),
        (8.5, "got 8.5"),
        (0, "got 0"),
        ("8", "got '8'"),
        (10**400, r"a finite number, got 1000.*\(401 characters\)"),
        (float("nan"), "got nan"),
    ],
)
def test_not_an_integer_is_a_value_error_naming_the_setting(value, match):
    with pytest.raises(ValueError, match=f"^window: expected .*{match}"):
        positive_int("window", value)


def test_counts_and_numbers():
    assert count("n", np.int64(0)) == 0 and positive("f", np.float32(1.5)) == 1.5
    assert non_negative("h", 0) == 0.0
    for check, bad in [(count, -1), (positive, 0.0), (non_negative, -1e-9), (positive, float("inf"))]:
        with pytest.raises(ValueError, match="^x: expected"):
            check("x", bad)
    with pytest.raises(ValueError, match="^x: expected a positive number, got False"):
        positive("x", False)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (["1.0", "2"], "got text"),
        ([True, False], "got true/false values"),
        ([1 + 2j], "got complex numbers"),
        ([1, 10**400], "got mixed values"),
        ([[1, 2], [3]], "in rows of one length"),
        ([1.0, float("inf")], "got NaN or Inf"),
    ],
)
def test_real_array_refuses_what_is_not_a_real_number(value, match):
    with pytest.raises(ValueError, match=match):
        real_array(value)


def test_real_array_converts_numbers():
    array = real_array([[1, 2], [3, 4]])
    assert array.dtype == np.float64 and array.tolist() == [[1.0, 2.0], [3.0, 4.0]]

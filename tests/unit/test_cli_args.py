"""The shared argparse number types: a clear message for each bad value."""

from __future__ import annotations

import argparse

import pytest

from semiactive.cli_args import count, non_negative_float, positive_float


@pytest.mark.parametrize(
    ("fn", "text", "message"),
    [
        (positive_float, "abc", "not a number: 'abc'"),
        (positive_float, "0", "must be a positive number (got 0)"),
        (positive_float, "-1.5", "must be a positive number (got -1.5)"),
        (positive_float, "nan", "must be a finite number"),
        (positive_float, "inf", "must be a finite number"),
        (non_negative_float, "-0.1", "must be >= 0 (got -0.1)"),
        (count, "1.5", "not a whole number: '1.5'"),
        (count, "0", "must be >= 1 (got 0)"),
    ],
)
def test_bad_values(fn: object, text: str, message: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError) as err:
        fn(text)  # type: ignore[operator]
    assert str(err.value).startswith(message)


def test_good_values() -> None:
    assert positive_float("2.5") == 2.5
    assert non_negative_float("0") == 0.0
    assert count("3") == 3

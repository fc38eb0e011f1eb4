"""skycov._validate: the one set of rules for user input, each error naming the key, the value
and what is allowed (pinned messages)."""

import math

import numpy as np
import pytest

from skycov import _validate as v


@pytest.mark.parametrize("call, message", [
    (lambda: v.number("k", "x"), "invalid k = 'x': a number"),
    (lambda: v.number("k", True), "invalid k = True: a number"),
    (lambda: v.number("k", math.inf), "invalid k = inf: a finite number"),
    (lambda: v.number("k", 2.5, integer=True), "invalid k = 2.5: a whole number"),
    (lambda: v.number("k", 0.0, lo=0.0, lo_open=True), "invalid k = 0.0: must be > 0.0"),
    (lambda: v.number("k", -1, lo=0), "invalid k = -1: must be ≥ 0"),
    (lambda: v.number("k", 2.0, hi=1.0, unit="Hz"), "invalid k = 2.0: must be ≤ 1.0 Hz"),
    (lambda: v.number("k", np.float64(1.5), hi=1.0), "invalid k = 1.5: must be ≤ 1.0"),
    (lambda: v.positive("f", 0.0, unit="Hz"), "invalid f = 0.0: must be > 0.0 Hz"),
    (lambda: v.number_list("r", ["1", 2]), "invalid r[0] = '1': a number"),
    (lambda: v.pair("p", [1.0], "(lon, lat)"), "invalid p = [1.0]: (lon, lat)"),
    (lambda: v.pair("p", "ab", "(lon, lat)"), "invalid p = 'ab': (lon, lat)"),
    (lambda: v.table("s", 3, "the [s] section"),
     "invalid s = 3: the [s] section (a [section] or { … } table), not a int"),
    (lambda: v.boolean("b", "no"), "invalid b = 'no': true or false"),
    (lambda: v.frequencies("f_hz", [0.0, 1.0]), "invalid f_hz: frequencies must be finite and > 0 Hz"),
])
def test_messages(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert str(err.value) == message


def test_accepted_values():
    assert v.number("k", "2", integer=True) == 2 and isinstance(v.number("k", 2.0, integer=True), int)
    assert v.number_list("r", (1, 2.5)) == [1.0, 2.5] and v.number_list("r", 3) == [3.0]
    assert v.pair("p", np.array([1, 2]), "") == (1.0, 2.0)
    assert v.frequencies("f", [0.0, 1.0], allow_zero=True).tolist() == [0.0, 1.0]
    assert v.noll_modes([2, 3.0]) == [2, 3]

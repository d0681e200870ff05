"""Any text in a pose column is a pose or one InputError: never another exception, a warning,
or a transform that is not rigid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calib.errors import InputError
from calib.io import parse_pose_literal

pytestmark = pytest.mark.filterwarnings("error")

NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**30, 10**30).map(str),
                    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e999", "9E9", "", "'x'", "0x10", "--1", "1.2.3"]))


def check(text: str) -> None:
    try:
        _, T = parse_pose_literal(text)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(T))
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9) and np.linalg.det(T[:3, :3]) > 0


@settings(max_examples=300, deadline=None)
@given(st.lists(NUMBERS, min_size=0, max_size=9), st.sampled_from(["kuka", "abb", "ur", "fanuc"]))
def test_shaped_literals(values, form):
    v = (values + ["0"] * 9)[:9]
    text = {"kuka": "{{X {},Y {},Z {},A {},B {},C {}}}".format(*v[:6]),
            "abb": "[[{},{},{}],[{},{},{},{}]]".format(*v[:7]),
            "ur": "p[{},{},{},{},{},{}]".format(*v[:6]),
            "fanuc": "X {} Y {} Z {} W {} P {} R {}".format(*v[:6])}[form]
    check(text)


@pytest.mark.parametrize("text", ["[[1,2,3],[nan,0,0,0]]", "p[0,0,0,nan,0,0]", "{X 1,Y 1,Z 1,A 1e999,B 0,C 0}",
                                  "X 1 Y 2 Z 3 W 4 P 5 R 1e400", "[[1e999,2,3],[1,0,0,0]]", "[[1,2,3],[0,0,0,0]]",
                                  "{X 1e300,Y 0,Z 0,A 0,B 0,C 0}", "[[0,0,0],[0,0,0,1.3e154]]"])
def test_non_finite_or_huge(text):
    with pytest.raises(InputError, match="not finite|out of range|not a rotation"):
        parse_pose_literal(text)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="{}[]pPXYZABCWR:=,.-+0123456789eE 'E6POS", max_size=60))
def test_any_text(text):
    check(text)

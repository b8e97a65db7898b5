"""The CLI's JSON output: strict JSON, whatever non-finite numbers the results hold."""

import json
import math

import numpy as np
import pytest

from tsigl.cli import _dumps


def _refuse(token):
    raise ValueError(f"non-standard JSON token {token}")


def test_json_output_turns_non_finite_numbers_into_null_and_keeps_the_rest():
    res = {"rate": float("nan"), "inf": math.inf, "neg": -np.inf, "x": np.float64(0.25), "n": 3,
           "nested": [{"a": float("nan"), "b": (1.5, float("inf"))}], "name": "tuna_can", "flag": True, "none": None}
    out = _dumps(res)
    with pytest.raises(ValueError):  # what Python's default would have printed, and strict parsers refuse
        json.loads(json.dumps(res), parse_constant=_refuse)
    assert json.loads(out, parse_constant=_refuse) == {
        "rate": None, "inf": None, "neg": None, "x": 0.25, "n": 3, "nested": [{"a": None, "b": [1.5, None]}],
        "name": "tuna_can", "flag": True, "none": None}
    assert _dumps({"a": 1}, indent=2) == '{\n  "a": 1\n}'

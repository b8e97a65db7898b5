"""Strict JSON out of the CLI and in results files, whatever non-finite numbers the results hold."""

import json
import math

import numpy as np
import pytest

from tsigl import jsonio
from tsigl.experiments.runner import _write_json

RES = {"rate": float("nan"), "inf": math.inf, "neg": -np.inf, "x": np.float64(0.25), "n": 3,
       "nested": [{"a": float("nan"), "b": (1.5, float("inf"))}], "name": "tuna_can", "flag": True, "none": None}
STRICT = {"rate": None, "inf": None, "neg": None, "x": 0.25, "n": 3, "nested": [{"a": None, "b": [1.5, None]}],
          "name": "tuna_can", "flag": True, "none": None}


def test_cli_json_turns_non_finite_numbers_into_null_and_keeps_the_rest():
    with pytest.raises(ValueError, match="NaN"):  # what Python's default would print, and strict parsers refuse
        jsonio.loads_strict(json.dumps(RES))
    assert jsonio.loads_strict(jsonio.dumps(RES)) == STRICT
    assert jsonio.dumps({"a": 1}, indent=2) == '{\n  "a": 1\n}'


def test_results_files_are_strict_json_and_read_back_as_nan_where_numbers_are_expected(tmp_path):
    # a step response after a drop: the error of the dropped env is undefined from then on
    err = np.array([[0.5, 0.3, 0.1], [0.5, np.nan, np.nan]])
    f = tmp_path / "step" / "result.json"
    _write_json(f, {"result": {"error": err, "dropped": np.int64(1)}, **RES})
    back = jsonio.loads_strict(f.read_text())
    assert back["result"]["error"] == [[0.5, 0.3, 0.1], [0.5, None, None]] and back["result"]["dropped"] == 1
    assert {k: back[k] for k in STRICT} == STRICT
    # what the step-response summary does with it
    np.testing.assert_array_equal(np.array(back["result"]["error"], dtype=float), err)


def test_read_jsonl_reads_one_object_per_line_and_refuses_a_missing_file_unless_told(tmp_path):
    f = tmp_path / "metrics.jsonl"
    f.write_text('{"iteration": 0, "ema": 1.5}\n\n{"iteration": 1, "ema": null}\n')
    assert jsonio.read_jsonl(f) == [{"iteration": 0, "ema": 1.5}, {"iteration": 1, "ema": None}]
    assert jsonio.read_jsonl(tmp_path / "none.jsonl", missing_ok=True) == []
    with pytest.raises(FileNotFoundError):
        jsonio.read_jsonl(tmp_path / "none.jsonl")

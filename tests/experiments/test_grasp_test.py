"""Skill 1 on the cuboid: the grasp withstands the paper's 4.6 N and springs back after the pulse."""

import subprocess
import sys

import pytest

from tsigl.experiments.grasp_test import GraspTestConfig, pulse_test, ramp_test


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("TSIGL_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


def test_cuboid_withstands_4_6_newtons_and_returns():
    cfg = GraspTestConfig(ramp_rate=10.0, ramp_max_n=12.0)
    ramp = ramp_test("cuboid", cfg)
    assert ramp["max_force_n"] >= 4.6, ramp
    pulse = pulse_test("cuboid", cfg)
    assert pulse["dropped_in_pulse"] == []
    assert pulse["return_error_mm"] <= 5.0, pulse["return_error_by_direction_mm"]
    # the pulse really displaced the object, and it came back towards the start
    for d, peak in pulse["peak_by_direction_mm"].items():
        assert pulse["return_error_by_direction_mm"][d] < 0.8 * peak, d


def test_without_springs_the_object_stays_displaced():
    """u_stable alone has no restoring force: the joint springs bring the object back after a push."""
    springs = pulse_test("cuboid", GraspTestConfig())
    none = pulse_test("cuboid", GraspTestConfig(joint_stiffness=1e-9))
    assert none["return_error_held_directions_mm"] > springs["return_error_held_directions_mm"]


def test_cli_rejects_unknown_object():
    out = subprocess.run([sys.executable, "-m", "tsigl.cli", "grasp-test", "--object", "banana", "--json"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert "unknown object 'banana'" in out.stderr and "Traceback" not in out.stderr

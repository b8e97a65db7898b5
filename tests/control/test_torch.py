"""FTODG and the CBF filter on torch tensors: the same numbers as numpy, computed in torch on the tensors'
device (no copy to numpy on the exact path), on the CPU always and on CUDA where there is one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from tsigl.control.cbf import CBFConfig, CBFFilter, split_reorient_gains, static_tip_forces
from tsigl.control.ftodg import FTODGConfig, HandState, ftodg_apply, ftodg_terms, ftodg_torques
from tests.scripts import load_script

TOL = 1e-10
DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA"))]


@pytest.fixture(scope="module")
def ex():
    return load_script("examples/own_hand.py")


@pytest.fixture
def no_host_copies(monkeypatch):
    """Fail if a tensor is turned into a numpy array (``np.asarray(t)``, ``t.numpy()``, ``t.cpu()``)."""
    def refuse(*a, **k):
        raise AssertionError("a tensor was copied to numpy")
    monkeypatch.setattr(torch.Tensor, "__array__", refuse)
    monkeypatch.setattr(torch.Tensor, "numpy", refuse)
    monkeypatch.setattr(torch.Tensor, "cpu", refuse)


def _t(x, device):
    return torch.as_tensor(np.asarray(x), device=device)


def _close(t, a, what):
    assert torch.is_tensor(t), f"{what} is {type(t).__name__}, not a tensor"
    got = t.detach().to("cpu")
    np.testing.assert_allclose(np.array(got.tolist(), dtype=float), np.asarray(a, dtype=float), rtol=0, atol=TOL,
                               err_msg=what)


def _state(out, device):
    s = out["state"]
    return HandState(tips=_t(s.tips, device), J=_t(s.J, device), qd=_t(s.qd, device),
                     joint_mask=_t(s.joint_mask, device), obj_pos=_t(s.obj_pos, device), obj_rot=_t(s.obj_rot, device))


@pytest.mark.parametrize("device", DEVICES)
def test_reposition_step_matches_numpy(ex, device, no_host_copies):
    out = ex.run(n_envs=32, seed=5)  # numpy; unsafe gains included, so the solver runs
    assert out["cbf"].changed.sum() >= 2
    state = _state(out, device)
    assert state.tips.device.type == device and state.tips.dtype == torch.float64
    terms = ftodg_terms(state, ex.FTODG_CONFIG, x_d=_t(out["x_d"], device))
    for f in ("x_vf", "l_n", "f_stable", "u_stable", "e_pos"):
        _close(getattr(terms, f), getattr(out["terms"], f), f)
    res = CBFFilter(ex.CBF_CONFIG, ex.FTODG_CONFIG)(_t(out["K_RL"], device), state, terms)
    for f in ("K", "K_CBF", "eps", "h_min_before", "h_max_after", "a", "b", "force_before", "force_after"):
        _close(getattr(res, f), getattr(out["cbf"], f), f)
    assert res.K.device.type == device and res.changed.tolist() == out["cbf"].changed.tolist()
    u = ftodg_apply(state, terms, P=res.K).u
    _close(u, out["torques"], "u")


@pytest.mark.parametrize("device", DEVICES)
def test_reorientation_step_matches_numpy(ex, device, no_host_copies):
    out = ex.run(n_envs=24, seed=2)
    rng = np.random.default_rng(0)
    cfg = dataclasses.replace(ex.FTODG_CONFIG, sense_object_orientation=True)
    ccfg = CBFConfig(skill="reorient", f_min=2.0, f_max=10.0, k_max=10.0)
    R_d = ex._rotation(np.tile([0.0, 0.0, 1.0], (24, 1)), rng.uniform(-0.3, 0.3, 24)) @ out["R_obj"]
    K_RL = rng.uniform(-0.2, 1.4, (24, 3, 6)) * 10.0  # outside the box too
    ref_terms = ftodg_terms(out["state"], cfg, R_d=R_d)
    ref = CBFFilter(ccfg, cfg)(K_RL, out["state"], ref_terms)
    ref_u = ftodg_apply(out["state"], ref_terms, *(None,), *split_reorient_gains(ref.K)).u
    state = _state(out, device)
    terms = ftodg_terms(state, cfg, R_d=_t(R_d, device))
    for f in ("R_vf", "omega", "omega_n", "omega_t", "e_n", "e_t", "l_t"):
        _close(getattr(terms, f), getattr(ref_terms, f), f)
    res = CBFFilter(ccfg, cfg)(_t(K_RL, device), state, terms)
    for f in ("K", "eps", "force_after"):
        _close(getattr(res, f), getattr(ref, f), f)
    _close(ftodg_apply(state, terms, None, *split_reorient_gains(res.K)).u, ref_u, "u")
    # the one-call form, with numpy goals beside torch readouts
    _close(ftodg_torques(state, cfg, O_n=res.K[..., :3], O_t=res.K[..., 3:], R_d=R_d).u, ref_u, "ftodg_torques")


def test_friction_rows_through_daqp_match_numpy(ex):
    """The DAQP path (friction rows) copies to the host, since DAQP is a C library, and gives the same."""
    out = ex.run(n_envs=16, seed=1)
    ccfg = dataclasses.replace(ex.CBF_CONFIG, friction_mu=0.5, method="reference")
    ref = CBFFilter(ccfg, ex.FTODG_CONFIG)(out["K_RL"], out["state"], out["terms"])
    state = _state(out, "cpu")
    terms = ftodg_terms(state, ex.FTODG_CONFIG, x_d=_t(out["x_d"], "cpu"))
    res = CBFFilter(ccfg, ex.FTODG_CONFIG)(_t(out["K_RL"], "cpu"), state, terms)
    for f in ("K", "eps", "friction_before", "friction_after"):
        _close(getattr(res, f), getattr(ref, f), f)


def test_numpy_in_numpy_out_and_helpers_follow_the_input(ex):
    out = ex.run(n_envs=4, seed=0)
    assert isinstance(out["cbf"].K, np.ndarray) and isinstance(out["torques"], np.ndarray)
    J, u = out["state"].J, out["torques"]
    _close(static_tip_forces(torch.as_tensor(J), torch.as_tensor(u)), static_tip_forces(J, u), "static_tip_forces")
    assert isinstance(static_tip_forces(J, u), np.ndarray)


def test_bad_torch_input_is_a_one_line_value_error(ex):
    out = ex.run(n_envs=2, seed=0)
    state = _state(out, "cpu")
    with pytest.raises(ValueError, match="joint_mask must be a bool array"):
        HandState(tips=state.tips, J=state.J, qd=state.qd, joint_mask=torch.ones(3, 3))
    with pytest.raises(ValueError, match="tips contains NaN"):
        HandState(tips=state.tips * float("nan"), J=state.J, qd=state.qd)
    cfg = FTODGConfig(fingers=ex.FINGERS, vf_frame_fingers=ex.VF_FRAME_FINGERS)
    with pytest.raises(ValueError, match="k_rl must have shape"):
        CBFFilter(ex.CBF_CONFIG, cfg)(torch.zeros(2, 3, 6), state, ftodg_terms(state, cfg, x_d=out["x_d"]))


@pytest.mark.parametrize("device", DEVICES)
def test_the_namespace_selects_as_numpy_does(device):
    # the exact QP solver's selections (tsigl.control.cbf_qp) through the torch namespace: broadcast
    # indices and the first True of rows with ties, as numpy gives them
    from tsigl.control._xp import namespace

    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 3, 7))
    xt = torch.as_tensor(x, device=device)
    xp = namespace(xt)
    for idx in (rng.integers(0, 7, (4, 3, 7)), rng.integers(0, 7, (4, 1, 1)), rng.integers(0, 7, (4, 3, 2))):
        got = xp.take_along_axis(xt, torch.as_tensor(idx, device=device), axis=-1)
        np.testing.assert_array_equal(got.cpu().numpy(), np.take_along_axis(x, idx, axis=-1))
    ok = rng.random((5, 9)) < 0.4
    ok[0], ok[1] = False, True  # none and all: numpy's argmax gives 0 for both
    for axis in (-1, 0):
        got = xp.argmax(torch.as_tensor(ok, device=device), axis=axis)
        np.testing.assert_array_equal(got.cpu().numpy(), np.argmax(ok, axis=axis))
    np.testing.assert_array_equal(xp.cumsum(torch.as_tensor(ok, device=device), axis=-1).cpu().numpy(),
                                  np.cumsum(ok, axis=-1))

"""docs/findings/grasp_quality.py: the angle between FTODG's grasp force and the sensed normals, per cached grasp."""


import numpy as np
from tests.scripts import load_script



def test_round_objects_are_grasped_along_their_normals_and_the_bottle_is_not():
    mod = load_script("docs/findings/grasp_quality.py")
    tuna = mod.grasp_angles("tuna_can", envs=8, grasp_version=1)
    bottle = mod.grasp_angles("mustard_bottle", envs=8, grasp_version=1)
    assert len(tuna) >= 4 and len(bottle) >= 2 and all(0 <= m < 1.0 for _, _, m in tuna + bottle)
    # a cylinder gripped around its axis: every finger pushes within 10 degrees of its normal
    assert max(np.nanmax(th) for _, th, _ in tuna) < 10.0
    # the elliptic bottle: a grasp whose force leans on friction by tan(theta) > 0.8
    assert max(np.tan(np.radians(np.nanmax(th))) for _, th, _ in bottle) > 0.8

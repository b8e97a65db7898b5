"""tsigl: theoretically stable in-grasp learning on a torque-controlled Shadow Hand.

Layers (each imports only from those listed before it; ``tests/test_layers.py`` checks every import, at
module level and inside functions): the helpers ``jsonio``, ``rotations``, ``overrides`` and ``gym_ids``
(none imports another part of tsigl) -> ``runfolder`` (the results folder of a long command) -> ``hand``
-> ``shapes`` (the object kinds) -> ``objects`` -> ``sim`` -> ``control`` (pure math, no MuJoCo or RL)
-> ``tasks`` -> ``rl`` -> ``bench`` -> ``viz`` (figures and videos of the data it is given) -> ``experiments``
(which draws its figures with ``viz``, imported where it draws them) -> ``demo`` -> ``cli``.

``import tsigl`` imports nothing else of the package. Where gymnasium is installed it registers the ids
``tsigl/Skill2Reposition-v0``, ``tsigl/Skill3Reorient-v0``, ``tsigl/Skill3ReorientEasy-v0`` and the LEAP
hand's ``tsigl/LeapSkill2Reposition-v0`` (string entry points, so MuJoCo loads only when ``gymnasium.make``
builds an env); ``gymnasium.register_envs(tsigl)`` then keeps the import in place for linters, as gymnasium
recommends.
"""

__version__ = "0.1.0"


def _register_gymnasium_ids() -> None:
    try:
        import gymnasium  # noqa: F401
    except ModuleNotFoundError as e:
        if e.name != "gymnasium":  # gymnasium is there but broken: say so
            raise
        return  # the core install (numpy and daqp): nothing to register with
    from tsigl.gym_ids import register

    register()


_register_gymnasium_ids()

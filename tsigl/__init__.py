"""tsigl: theoretically stable in-grasp learning on a torque-controlled Shadow Hand.

Layers (each imports only from those listed before it): ``hand`` -> ``objects`` -> ``sim`` ->
``control`` (pure math, no MuJoCo or RL) -> ``tasks`` -> ``rl`` -> ``experiments`` -> ``viz`` -> ``cli``.
"""

__version__ = "0.1.0"

"""Pure batched control math: FTODG (``ftodg``) and the CBF gain filter (``cbf``, ``cbf_qp``).

No MuJoCo or RL imports live in this package, so the controller and the filter can be reused on any hand.
"""

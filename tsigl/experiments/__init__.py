"""The paper's experiments: Skill 1 grasp test, ablations, end-to-end baselines, deployment, step response."""

"""RL adapters: rsl_rl VecEnv, gymnasium envs, PPO training and evaluation."""

"""RL agents (Stable-Baselines3: SAC, TD3, PPO) trained on the env's reward — built in a later issue."""

"""HPA-MoEC, its ablations, and the Stable-Baselines3 baselines."""

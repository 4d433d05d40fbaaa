"""The paper's MDP as Gymnasium environments: observation, action modes, rewards, metrics."""

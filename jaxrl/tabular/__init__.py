"""Tabular learners: Q-learning on a set of samples (the notes' Algorithm 4,
`q_learning.py`) and online epsilon-greedy Q-learning and SARSA (`online.py`)."""

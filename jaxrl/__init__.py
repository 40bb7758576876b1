"""jaxrl: JAX-accelerated, vectorized reinforcement learning.

Exact dynamic programming over batched tabular MDPs, tabular Q-learning (the
lecture notes' Algorithm 4, and online with epsilon-greedy exploration) and one
`train` entry point, built on the environment layer `envs`.
"""

from jaxrl.planning import (DPResult, finite_horizon, greedy, policy_evaluation,
                            policy_iteration, q_value_iteration, value_iteration)
from jaxrl.schedules import Schedule
from jaxrl.tabular.exploration import epsilon_greedy, epsilon_greedy_probs
from jaxrl.tabular.q_learning import (Transitions, q_learning_from_samples,
                                      q_learning_update, sample_transitions)
from jaxrl.train import ALGORITHMS, DivergenceWarning, TrainResult, train

__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS", "DPResult", "DivergenceWarning", "Schedule", "TrainResult", "Transitions",
    "epsilon_greedy", "epsilon_greedy_probs", "finite_horizon", "greedy",
    "policy_evaluation", "policy_iteration", "q_learning_from_samples",
    "q_learning_update", "q_value_iteration", "sample_transitions", "train",
    "value_iteration",
]

"""Deep learners: networks, advantage estimation and the policy-gradient learners."""

"""What does an action need and change? Algorithm 1, the PDDL domain, soundness."""

"""The LEAGUE loop: task execution (Alg. 2), skill curriculum (Alg. 1), evaluation, runs."""

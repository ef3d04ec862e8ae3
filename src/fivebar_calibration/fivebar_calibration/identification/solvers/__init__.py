"""The identification methods: the paper's iterative method and the regressions."""

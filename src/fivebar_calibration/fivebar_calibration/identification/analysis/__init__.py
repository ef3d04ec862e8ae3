"""What a fit means: statistics, identifiability, residual patterns, prediction, validation,
pose selection."""

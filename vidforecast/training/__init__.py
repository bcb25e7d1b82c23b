"""Training, evaluation and benchmarking of the forecaster."""

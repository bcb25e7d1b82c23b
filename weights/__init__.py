"""The shipped weights and their model cards, installed as ``vidforecast.weights_data`` (package data)."""

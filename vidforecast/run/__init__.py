"""``vidforecast run``: its options, its inputs, the stages in order and the summary."""

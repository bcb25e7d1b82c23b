"""The causal stream engine: each person forecast frame by frame from the past only."""

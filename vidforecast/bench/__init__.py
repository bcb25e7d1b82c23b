"""``vidforecast bench``: the speed and memory benchmarks."""

"""`vidforecast bench`'s tables: printed from the result dict, either part on its own."""

from rich.console import Console

from vidforecast.bench.suite import print_bench_tables

CONFIGS = {
    "default": "small",
    "threads_all": 2,
    "torch": "2.x",
    "configs": {
        name: {
            "params": 1234,
            "latency_ms": {
                "batch1_threads1": {"median": 1.0, "p90": 2.0},
                "batch1_all_threads": {"median": 0.5, "p90": 1},
            },
            "batch256_forecasts_per_s": 9999.0,
        }
        for name in ("small", "tiny")
    },
}
PIPELINE = {
    "repeats": 3,
    **{
        mode: {
            "realtime_factor": 1.5,
            "realtime_factor_runs": [1.4, 1.5, 1.6],
            "ms_per_frame": {"load": 1.0, "render": 9.0},
        }
        for mode in ("with_video", "no_video")
    },
}


def _printed(result: dict) -> str:
    console = Console(record=True, width=400)
    print_bench_tables(result, console)
    return console.export_text()


def test_configurations_alone_then_the_pipeline_alone():
    text = _printed(CONFIGS)
    assert "2CH-TR forecast timing on this CPU (2 threads, torch 2.x)" in text
    assert "small (default)" in text and "1,234" in text and "9,999" in text
    assert "interleaved runs" not in text
    text = _printed({"pipeline": PIPELINE})
    assert "medians of 3 interleaved runs" in text and "with video" in text and "1.40 1.50 1.60" in text
    assert "forecast timing" not in text


def test_both_tables_from_one_result():
    text = _printed({**CONFIGS, "pipeline": PIPELINE})
    assert text.index("forecast timing") < text.index("interleaved runs")

"""Printing evaluation tables and storing them in a model card."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

METRICS = (("mpjpe_mm", "MPJPE mm"), ("root_mm", "root mm"), ("orient_deg", "orient deg"))


def print_tables(result: dict, console: Console | None = None) -> None:
    console = console or Console()
    for split, body in result["splits"].items():
        table = Table(title=f"{split} ({body['windows']} windows)")
        table.add_column("model")
        table.add_column("metric")
        for ms in body["horizons_ms"]:
            table.add_column(f"{ms} ms", justify="right")
        for model, metrics in body["models"].items():
            for key, label in METRICS:
                table.add_row(model, label, *(f"{v:.1f}" if "mm" in key else f"{v:.2f}" for v in metrics[key]))
        console.print(table)

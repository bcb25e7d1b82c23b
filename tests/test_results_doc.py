"""The docs' results tables come from the model cards: generated, idempotent, and kept current."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.evaluation.results import (
    DEFAULT_PAGES,
    H36M_CARD,
    SMPL_CARD,
    fill_markers,
    render_blocks,
    write_results,
)
from vidforecast.forecast.weights import WEIGHTS_DIR

REPO = Path(__file__).resolve().parents[1]


def _card(name: str) -> dict:
    return json.loads((WEIGHTS_DIR / name).read_text())


def test_tables_hold_the_cards_numbers():
    blocks = render_blocks(WEIGHTS_DIR)
    smpl, h36m = _card(SMPL_CARD), _card(H36M_CARD)
    split = smpl["evaluation"]["splits"]["h36m_test"]
    i400 = split["horizons_ms"].index(400)
    model, zero = split["models"]["2CH-TR"], split["models"]["zero-velocity"]
    row = f"| 2CH-TR | MPJPE mm | {' | '.join(f'{v:.1f}' for v in model['mpjpe_mm'])} |"
    assert row in blocks["smpl"]
    assert f"| {model['mpjpe_mm'][i400]:.1f} | {zero['mpjpe_mm'][i400]:.1f} |" in blocks["summary"]
    assert f"{model['orient_deg'][-1]:.2f}" in blocks["smpl"]
    assert f"({split['windows']} windows)" in blocks["smpl"]
    cmu = smpl["evaluation"]["splits"]["cmu_expmap_test@occluded80"]["models"]["2CH-TR (model recovery)"]
    assert f"| cmu_expmap_test 80% | model recovery | {cmu['mpjpe_mm'][0]:.1f} |" in blocks["smpl-occlusion"]
    euler = h36m["evaluation_h36m-euler"]
    assert " | ".join(f"{v:.3f}" for v in euler["mean"]["2CH-TR"]) in blocks["h36m-euler"]
    walking = h36m["evaluation_h36m-3d"]["actions"]["walking"]["zero-velocity"]
    assert f"| walking | zero-velocity | {walking[0]:.1f} |" in blocks["h36m-3d"]
    small = smpl["benchmark"]["configs"]["small"]
    one = small["latency_ms"]["batch1_threads1"]
    assert f"| small (default) | {small['params']:,} | {one['median']:.2f} / {one['p90']:.2f} |" in blocks["bench"]
    rtf = smpl["benchmark"]["pipeline"]["with_video"]["realtime_factor"]
    assert f"| with video | {rtf:.2f} (" in blocks["bench-pipeline"]


def test_a_second_run_changes_nothing(tmp_path):
    pages = [tmp_path / p.name for p in DEFAULT_PAGES]
    for src, dst in zip(DEFAULT_PAGES, pages):
        shutil.copy(REPO / src, dst)
    (tmp_path / "results.md").write_text("# R\n\n<!-- results:smpl -->\nstale\n<!-- /results:smpl -->\n\nend\n")
    first = write_results(pages, WEIGHTS_DIR)
    assert dict(first)[tmp_path / "results.md"] is True
    text = {p: p.read_text() for p in pages}
    assert "stale" not in text[tmp_path / "results.md"] and text[tmp_path / "results.md"].endswith("\nend\n")
    assert write_results(pages, WEIGHTS_DIR) == [(p, False) for p in pages]
    assert {p: p.read_text() for p in pages} == text


def test_the_repos_pages_are_current():
    """Fails when a card changed and `make docs` was not run."""
    blocks = render_blocks(WEIGHTS_DIR)
    for page in DEFAULT_PAGES:
        text = (REPO / page).read_text()
        assert fill_markers(text, blocks, page) == text, f"{page} is stale: run `make docs`"


def test_a_page_without_markers_is_one_sentence(tmp_path):
    page = tmp_path / "plain.md"
    page.write_text("# No tables here\n")
    with pytest.raises(InputError) as err:
        write_results([page], WEIGHTS_DIR)
    message = str(err.value)
    assert message.startswith(str(page)) and "no <!-- results:NAME -->" in message and message.endswith(".")
    assert page.read_text() == "# No tables here\n"
    result = CliRunner().invoke(app, ["results", "--out", str(page)])
    assert result.exit_code == 1 and "no <!-- results:NAME -->" in result.output


def test_unknown_and_unclosed_blocks_are_refused(tmp_path):
    blocks = render_blocks(WEIGHTS_DIR)
    with pytest.raises(InputError, match="'nope'"):
        fill_markers("<!-- results:nope -->\n<!-- /results:nope -->\n", blocks, tmp_path / "a.md")
    with pytest.raises(InputError, match="without its"):
        fill_markers("<!-- results:smpl -->\nno end\n", blocks, tmp_path / "b.md")


def test_the_peer_table_and_notes_come_from_the_peers_rows(tmp_path):
    """With siMLPe rows in the cards, the peer block lists 2CH-TR, siMLPe and zero-velocity per benchmark,
    and the protocol tables say where the peer is below the 2CH-TR."""
    shutil.copy(WEIGHTS_DIR / SMPL_CARD, tmp_path / SMPL_CARD)
    h36m = _card(H36M_CARD)
    for protocol in ("h36m-euler", "h36m-3d"):  # the shipped peer's rows out: the cards as before the peer
        ev = h36m[f"evaluation_{protocol}"]
        ev["mean"].pop("siMLPe", None)
        for rows in ev["actions"].values():
            rows.pop("siMLPe", None)
    (tmp_path / H36M_CARD).write_text(json.dumps(h36m))
    assert render_blocks(tmp_path)["peer"] == "No model card holds the peer's figures yet."
    euler = h36m["evaluation_h36m-euler"]
    ours = euler["mean"]["2CH-TR"]
    euler["mean"] = {"2CH-TR": ours, "siMLPe": [v * 1.1 for v in ours], "zero-velocity": euler["mean"]["zero-velocity"]}
    for action, rows in euler["actions"].items():  # the peer wins one cell only: walking at 80 ms
        rows["siMLPe"] = [v * (0.5 if (action == "walking" and k == 0) else 1.1) for k, v in enumerate(rows["2CH-TR"])]
    (tmp_path / H36M_CARD).write_text(json.dumps(h36m))
    blocks = render_blocks(tmp_path)
    peer_mean = " | ".join(f"{v:.3f}" for v in euler["mean"]["siMLPe"])
    assert f"| S11 h36m-euler mean (rad) | siMLPe | {peer_mean} |" in blocks["peer"]
    assert "| S11 h36m-euler mean (rad) | 2CH-TR |" in blocks["peer"] and "h36m-3d" not in blocks["peer"]
    assert "where the siMLPe peer is below 2CH-TR: 1 of 84 (walking at 80 ms)." in blocks["h36m-euler"]
    assert "| walking | siMLPe |" in blocks["h36m-euler"]

"""``vidforecast results``: the docs' tables of numbers, generated from the model cards.

The prose is written by hand; each table sits between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->``,
whose inside :func:`fill_markers` replaces with block NAME of :data:`BLOCKS`. Filling twice changes nothing.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

from vidforecast.core.errors import InputError
from vidforecast.core.files import write_text_atomic
from vidforecast.evaluation.horizons import HORIZONS_MS

SMPL_CARD = "2chtr_smpl_trans.json"
H36M_CARD = "2chtr_h36m.json"
# the SMPL weights' first stage, trained on motion capture alone: the recipe the SMPL peer was trained with
MOCAP_CARD = "2chtr_smpl_trans_mocap.json"
DEFAULT_PAGES = (Path("docs/results.md"), Path("docs/performance.md"), Path("README.md"))
METRICS = (("mpjpe_mm", "MPJPE mm", "{:.1f}"), ("root_mm", "root mm", "{:.1f}"), ("orient_deg", "orient deg", "{:.2f}"))
DAMPED = "damped-const-velocity"
PEER = "siMLPe"  # the peer forecaster's rows (vidforecast.forecast.simlpe)
SPLIT_NAMES = {"h36m_test": "H3.6M S11", "bandai_namco_test": "Bandai-Namco", "cmu_expmap_test": "CMU test folder"}
_BLOCK = re.compile(r"<!-- results:([a-z0-9-]+) -->\n.*?<!-- /results:\1 -->", re.S)
Cards = dict[str, dict]


def _table(header: list[str], rows: list[list[str]]) -> str:
    return "\n".join("| " + " | ".join(cells) + " |" for cells in [header, ["---"] * len(header), *rows])


def _ms(horizons: list[int]) -> list[str]:
    return [str(h) for h in horizons[:-1]] + [f"{horizons[-1]} ms"]


def _need(cards: Cards, card: str, key: str) -> dict:
    if key not in cards[card]:
        raise InputError(card, f"has no '{key}' section (run the command that fills it with --update-card)")
    return cards[card][key]


def _splits(cards: Cards, occluded: bool = False) -> dict[str, dict]:
    return {n: b for n, b in _need(cards, SMPL_CARD, "evaluation")["splits"].items() if ("@" in n) == occluded}


def _at(body: dict, model: str, metric: str, ms: int) -> float:
    return body["models"][model][metric][body["horizons_ms"].index(ms)]


def smpl_tables(cards: Cards) -> str:
    """One table per held-out split: 2CH-TR and the baselines, three metrics at each horizon."""
    parts = []
    for split, body in _splits(cards).items():
        rows = [[m, lab, *(f.format(v) for v in r[k])] for m, r in body["models"].items() for k, lab, f in METRICS]
        table = _table(["model", "metric", *_ms(body["horizons_ms"])], rows)
        parts.append(f"**{split}** ({body['windows']} windows)\n\n{table}")
    return "\n\n".join(parts)


def occlusion_table(cards: Cards) -> str:
    """MPJPE with 40% / 80% of the prefix hidden: the model's recovery against linear interpolation."""
    rows = []
    for name, body in _splits(cards, occluded=True).items():
        split, percent = name.split("@occluded")
        for model, metrics in body["models"].items():
            recovery = model.split("(")[-1].rstrip(")")
            rows.append([f"{split} {percent}%", recovery, *(f"{v:.1f}" for v in metrics["mpjpe_mm"])])
    return _table(["split", "recovery", *_ms(_need(cards, SMPL_CARD, "evaluation")["horizons_ms"])], rows)


def goals_table(cards: Cards) -> str:
    """The model issue's goals, split by split: how far below zero-velocity, and the other checks."""
    goals = ((25, 400), (10, 1000))
    rows = [[f"MPJPE >= {goal}% below zero-velocity at {ms} ms"] for goal, ms in goals]
    rows += [["root error below damped const. velocity at 560 / 1000 ms (mm)"]]
    rows += [["80% occlusion: recovery beats linear interpolation at 1000 ms (mm)"]]
    occluded, clean = _splits(cards, occluded=True), _splits(cards)
    for split, b in clean.items():
        for row, (goal, ms) in zip(rows, goals):
            p = 100.0 * (1.0 - _at(b, "2CH-TR", "mpjpe_mm", ms) / _at(b, "zero-velocity", "mpjpe_mm", ms))
            row.append(f"{p:.1f}%" if p >= goal else f"**{p:.1f}%** (not met)")
        root = [(_at(b, "2CH-TR", "root_mm", ms), _at(b, DAMPED, "root_mm", ms)) for ms in (560, 1000)]
        rows[2].append(" / ".join(f"{a:.1f} vs {d:.1f}" for a, d in root))
        o = occluded[f"{split}@occluded80"]
        rec, lin = (_at(o, f"2CH-TR ({k})", "mpjpe_mm", 1000) for k in ("model recovery", "linear interpolation"))
        rows[3].append(f"{rec:.1f} vs {lin:.1f}")
    return _table(["goal", *(SPLIT_NAMES.get(s, s) for s in clean)], rows)


def summary_table(cards: Cards) -> str:
    """The README's table: MPJPE of the shipped model and of zero-velocity at 400 and 1000 ms."""
    models, rows = ("2CH-TR", "zero-velocity"), []
    for split, b in _splits(cards).items():
        cells = [f"{_at(b, m, 'mpjpe_mm', ms):.1f}" for ms in (400, 1000) for m in models]
        rows.append([f"{SPLIT_NAMES.get(split, split)} ({b['windows']} windows)", *cells])
    return _table(["held-out split", *(f"{m} {ms} ms" for ms in (400, 1000) for m in models)], rows)


def h36m_table(cards: Cards, protocol: str) -> str:
    """A Human3.6M protocol on its subject: every action and the mean, 2CH-TR beside the peer (when the
    card has it) and zero-velocity."""
    ev = _need(cards, H36M_CARD, f"evaluation_{protocol}")
    fmt, models, hz = ("{:.3f}" if ev["unit"] == "rad" else "{:.1f}"), tuple(ev["mean"]), ev["horizons_ms"]
    actions: dict[str, dict] = ev["actions"]
    rows = [[a, m, *(fmt.format(v) for v in r[m])] for a, r in actions.items() for m in models]
    rows += [[f"**mean ({len(actions)} actions)**", m, *(fmt.format(v) for v in ev["mean"][m])] for m in models]
    note = (
        f"{ev['metric']} ({ev['unit']}), subject {ev['subject']}, {ev['n_windows']} windows per action; missing: "
        f"{', '.join(ev.get('missing', [])) or 'none'}. "
        + _cells_note(actions, hz, "2CH-TR", "zero-velocity", lambda m, o: m >= o, "not below zero-velocity")
    )
    if PEER in models:
        note += " " + _cells_note(
            actions, hz, PEER, "2CH-TR", lambda m, o: m < o, f"where the {PEER} peer is below 2CH-TR"
        )
    return _table(["action", "model", *_ms(hz)], rows) + "\n\n" + note


def _cells_note(
    actions: dict[str, dict], hz: list[int], model: str, other: str, keep: Callable[[float, float], bool], what: str
) -> str:
    """The (action x horizon) cells where ``keep(model's error, other's error)``, counted and listed."""
    cells = {a: [str(h) for h, m, o in zip(hz, r[model], r[other]) if keep(m, o)] for a, r in actions.items()}
    listed = "; ".join(f"{a} at {', '.join(w)} ms" for a, w in cells.items() if w)
    n = sum(map(len, cells.values()))
    return f"Cells (action x horizon) {what}: {n} of {len(actions) * len(hz)}" + (f" ({listed})." if listed else ".")


def peer_table(cards: Cards) -> str:
    """2CH-TR against the siMLPe peer, trained on the same windows: the S11 protocol means (and the
    SMPL splits, where an SMPL card holds the peer's rows: the first stage's, trained with the peer's recipe)."""
    rows = []
    for protocol in ("h36m-euler", "h36m-3d"):
        ev = cards[H36M_CARD].get(f"evaluation_{protocol}", {})
        if PEER not in ev.get("mean", {}):
            continue
        fmt = "{:.3f}" if ev["unit"] == "rad" else "{:.1f}"
        for m in ("2CH-TR", PEER, "zero-velocity"):
            rows.append([f"S11 {protocol} mean ({ev['unit']})", m, *(fmt.format(v) for v in ev["mean"][m])])
    for card, stage in ((SMPL_CARD, ""), (MOCAP_CARD, " (stage 1)")):
        for split, body in cards.get(card, {}).get("evaluation", {}).get("splits", {}).items():
            if "@" in split or PEER not in body["models"]:
                continue
            for m in ("2CH-TR", PEER, "zero-velocity"):
                label = m + stage if m == "2CH-TR" else m
                mpjpe = body["models"][m]["mpjpe_mm"]
                rows.append([f"{SPLIT_NAMES.get(split, split)} MPJPE (mm)", label, *(f"{v:.1f}" for v in mpjpe)])
    if not rows:
        return "No model card holds the peer's figures yet."
    return _table(["benchmark", "model", *_ms(list(HORIZONS_MS))], rows)


def bench_table(cards: Cards) -> str:
    """Forecast latency and throughput of every configuration, from the card's benchmark."""
    bench, rows = _need(cards, SMPL_CARD, "benchmark"), []
    for name, c in bench["configs"].items():
        lat = [c["latency_ms"][k] for k in ("batch1_threads1", "batch1_all_threads")]
        label = f"{name} (default)" if name == bench["default"] else name
        times = [f"{t['median']:.2f} / {t['p90']:.2f}" for t in lat]
        rows.append([label, f"{c['params']:,}", *times, f"{c['batch256_forecasts_per_s']:,.0f}"])
    header = ["config", "parameters", "batch 1, 1 thread: median / p90 ms"]
    header += [f"batch 1, {bench['threads_all']} threads: median / p90 ms", "batch 256: forecasts/s"]
    return _table(header, rows) + f"\n\ntorch {bench['torch']}."


def pipeline_table(cards: Cards) -> str:
    """``run``'s real-time factor and its stages' time per video frame, with and without video."""
    pipe = _need(cards, SMPL_CARD, "benchmark")["pipeline"]
    clip, stages, rows = pipe["clip"], ("load", "track", "forecast", "render"), []
    for mode, m in [(k, pipe[k]) for k in ("with_video", "no_video")]:
        runs = ", ".join(f"{r:.2f}" for r in m["realtime_factor_runs"])
        ms = [f"{m['ms_per_frame'][s]:.2f}" if s in m["ms_per_frame"] else "-" for s in stages]
        rows.append([mode.replace("_", " "), f"{m['realtime_factor']:.2f} ({runs})", *ms])
    caption = f"A generated {clip['width']}x{clip['height']}, {clip['fps']:g} fps clip of {clip['frames']} frames "
    caption += f"with {clip['persons']} people; medians of {pipe['repeats']} runs; stages in ms per video frame."
    return caption + "\n\n" + _table(["mode", "real-time factor (runs)", *stages], rows)


BLOCKS: dict[str, Callable[[Cards], str]] = {
    "summary": summary_table,
    "smpl": smpl_tables,
    "smpl-occlusion": occlusion_table,
    "smpl-goals": goals_table,
    "h36m-euler": lambda cards: h36m_table(cards, "h36m-euler"),
    "h36m-3d": lambda cards: h36m_table(cards, "h36m-3d"),
    "peer": peer_table,
    "bench": bench_table,
    "bench-pipeline": pipeline_table,
}


def render_blocks(weights_dir: Path) -> dict[str, str]:
    """Every block's Markdown, from the two model cards in ``weights_dir`` (and the first stage's, if there)."""
    cards: Cards = {}
    paths = [Path(weights_dir) / name for name in (SMPL_CARD, H36M_CARD, MOCAP_CARD)]
    for path in paths if paths[-1].exists() else paths[:-1]:
        try:
            cards[path.name] = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            reason = getattr(err, "strerror", None) or err
            raise InputError(path, f"cannot be read as a JSON model card ({reason})") from None
    try:
        return {name: make(cards) for name, make in BLOCKS.items()}
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise InputError(weights_dir, f"holds a model card without a field the tables need ({err!r})") from None


def render_results(weights_dir: Path) -> str:
    """Every table, each between its markers (what a page's blocks are filled with)."""
    blocks = render_blocks(weights_dir)
    return "\n\n".join(f"<!-- results:{n} -->\n\n{t}\n\n<!-- /results:{n} -->" for n, t in blocks.items()) + "\n"


def fill_markers(text: str, blocks: dict[str, str], source: Path) -> str:
    """``text`` with the inside of every ``<!-- results:NAME -->`` block replaced by ``blocks[NAME]``."""
    opened = re.findall(r"<!-- results:([a-z0-9-]+) -->", text)
    if not opened:
        raise InputError(source, "has no <!-- results:NAME --> ... <!-- /results:NAME --> markers, so nothing to fill")
    unknown = sorted(set(opened) - set(blocks))
    if unknown:
        raise InputError(source, f"has a results block {unknown[0]!r}; known blocks: {', '.join(blocks)}")
    if len(_BLOCK.findall(text)) != len(opened):
        raise InputError(source, "has a <!-- results:NAME --> line without its <!-- /results:NAME --> line")
    return _BLOCK.sub(lambda m: f"<!-- results:{m[1]} -->\n\n{blocks[m[1]]}\n\n<!-- /results:{m[1]} -->", text)


def write_results(pages: list[Path], weights_dir: Path) -> list[tuple[Path, bool]]:
    """Fill each page's blocks from the cards: (page, changed); a page already current is not rewritten."""
    blocks, filled = render_blocks(weights_dir), []
    for page in map(Path, pages):
        try:
            text = page.read_text()
        except OSError as err:
            raise InputError(page, f"cannot be read ({err.strerror})") from None
        filled.append((page, text, fill_markers(text, blocks, page)))  # every page checked before any is written
    for page, old, new in filled:
        if new != old:
            write_text_atomic(page, new)
    return [(page, new != old) for page, old, new in filled]

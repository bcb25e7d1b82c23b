import json

import pytest

from vidforecast.core.errors import InputError
from vidforecast.forecast.weights import card_path, read_card, update_card


def test_update_card_sets_one_entry_and_keeps_the_rest(tmp_path):
    weights = tmp_path / "m.safetensors"
    card_path(weights).write_text(json.dumps({"model": "x", "evaluation": {"old": 1}}, indent=2) + "\n")
    update_card(weights, "evaluation", {"new": 2})
    update_card(weights, "benchmark", {"ms": 1.5})
    assert read_card(weights) == {"model": "x", "evaluation": {"new": 2}, "benchmark": {"ms": 1.5}}
    assert card_path(weights).read_text().endswith("}\n")
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]  # no temporary file left behind


def test_update_card_starts_a_card_and_refuses_an_unwritable_folder(tmp_path):
    update_card(tmp_path / "new.safetensors", "benchmark", {"ms": 1.0})
    assert read_card(tmp_path / "new.safetensors") == {"benchmark": {"ms": 1.0}}
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="is a file, not a folder"):
        update_card(tmp_path / "file" / "w.safetensors", "benchmark", {})

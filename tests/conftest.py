from pathlib import Path

import pytest
import torch

# fixtures shared by several test files live with their helpers
pytest_plugins = ["helpers.protocols"]

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent (a user machine has no shared data)")
    return SHARED_DATA


@pytest.fixture
def one_thread():
    """Tiny models train faster on one thread, especially on a shared, busy machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(autouse=True)
def own_cache(tmp_path_factory, monkeypatch) -> Path:
    """Every test its own user cache: estimates (keyed by a video's content, so a sample copied by
    two tests would be one estimate) and their keys never reach ~/.cache, nor one test another's."""
    cache = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("VIDFORECAST_CACHE", str(cache))
    return cache

"""Fixtures of the bag tests."""
import pytest
from bag_samples import write_sample


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory):
    return write_sample(tmp_path_factory.mktemp("bag") / "sample.mcap", chunk_size=8000)

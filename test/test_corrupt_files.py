"""Broken files are refused with a message naming the file and the problem; the rest is used where safe.

Bags: a truncated or bit-flipped MCAP split loses only the episodes it held (the others convert
and the split is reported); a broken metadata.yaml refuses its bag, since it holds the episodes'
policies and qualities. Datasets: a truncated or bit-flipped parquet file (page checksums) and a
broken info.json are refused by name. Checkpoints: test_model_checkpoint.py.
"""
import shutil
from pathlib import Path

import pytest

from more_ros.data.convert import ConversionError, convert
from more_ros.data.dataset import DatasetError, MoreDataset
from more_ros.data.synthetic_bags import write_synthetic_bag

SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "sample"
SPLIT = "part-000-00-000/part-000-00-000_{}.mcap"


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:2000])


def _flip(path: Path, where: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.fixture
def sample_copy(tmp_path):
    shutil.copytree(SAMPLE, tmp_path / "bags")
    return tmp_path / "bags"


@pytest.mark.parametrize("damage", [_truncate, _flip])
def test_a_bad_split_costs_only_its_episode_and_is_reported_by_name(tmp_path, damage):
    bag = write_synthetic_bag(tmp_path / "bag", 3, 4)  # one split per episode
    damage(bag / "bag_1.mcap")
    info, errors = convert([bag], tmp_path / "ds", progress=False)
    assert info["total_episodes"] == 2
    assert [(Path(e.path).name, "unreadable split" in str(e)) for e in errors] == [("bag_1.mcap", True)], errors
    assert len(MoreDataset(tmp_path / "ds")) == info["total_frames"] == 8


def test_a_truncated_split_of_a_bag_without_hashes_costs_only_its_episode(sample_copy, tmp_path):
    # bags/sample predates the split hashes: a truncated split is still found by reading it
    _truncate(sample_copy / SPLIT.format(3))
    info, errors = convert([sample_copy], tmp_path / "ds", progress=False)
    assert info["total_episodes"] == 11  # of the sample's 12, one per split
    assert any(e.path.endswith("part-000-00-000_3.mcap") and "unreadable split" in str(e) for e in errors), errors


def test_a_broken_metadata_yaml_refuses_its_bag_by_name(sample_copy, tmp_path):
    with open(sample_copy / "part-000-00-000" / "metadata.yaml", "a") as f:
        f.write("garbage: [\n")
    with pytest.raises(ConversionError, match=r"metadata\.yaml: unreadable metadata\.yaml"):
        convert([sample_copy], tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds").exists()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "ds"
    convert([SAMPLE], out, progress=False)
    return out


@pytest.mark.parametrize("rel, damage, problem", [
    ("meta/info.json", lambda p: p.write_text('{"fps": 5,'), "not JSON"),
    ("data/chunk-000/file-000.parquet", _truncate, "unreadable parquet"),
    ("data/chunk-000/file-000.parquet", _flip, "unreadable parquet"),  # the page checksum catches it
    ("meta/tasks.parquet", lambda p: p.write_text("junk"), "unreadable parquet"),
    ("meta/episodes/chunk-000/file-000.parquet", _truncate, "unreadable parquet"),
])
def test_a_broken_dataset_file_is_refused_by_name(dataset, tmp_path, rel, damage, problem):
    copy = tmp_path / "ds"
    shutil.copytree(dataset, copy)
    damage(copy / rel)
    with pytest.raises(DatasetError, match=f"{copy / rel}: {problem}"):
        ds = MoreDataset(copy)
        for i in range(len(ds)):
            ds[i]

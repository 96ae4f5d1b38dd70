"""collect --workers: several simulator processes, one dataset, disjoint seeds, resumable, guarded."""
import pytest

from e2e_course.record.collect import collect
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.record.recorder import DatasetRecorder


def test_two_workers_write_one_valid_dataset_with_disjoint_seeds_and_resume(tmp_path):
    out = tmp_path / "ds"
    r = collect(out, frames=90, workers=2, preset="quick", episode_seconds=3, progress=False)
    ds = open_dataset(out)
    assert r.frames == len(ds) == 90 and len(ds.roots) == 2
    seeds = [set(open_dataset(root).manifest["seeds"]) for root in ds.roots]
    assert seeds[0] and seeds[1] and not seeds[0] & seeds[1]
    assert len(set(ds.episodes.tolist())) == len(ds.manifest["episodes"])      # episodes stay distinct
    again = collect(out, frames=120, workers=2, preset="quick", episode_seconds=3, progress=False)
    assert again.frames == 120 and again.new_frames == 30 and len(open_dataset(out)) == 120
    with pytest.raises(DatasetError, match="was collected with 2 workers; pass --workers 2"):
        collect(out, frames=150, workers=3, preset="quick", progress=False)


def test_a_folder_being_written_is_refused_to_a_second_writer(tmp_path):
    first = DatasetRecorder(tmp_path / "ds", (4, 4, 3), "highway", 10.0)
    lock = tmp_path / "ds" / ".writer.lock"
    lock.write_text("1")                       # as if process 1 (always alive) were writing it
    with pytest.raises(DatasetError, match="being written by another recording \\(process 1\\)"):
        DatasetRecorder(tmp_path / "ds", (4, 4, 3), "highway", 10.0)
    lock.write_text("999999999")               # a writer that died: its lock is taken over
    DatasetRecorder(tmp_path / "ds", (4, 4, 3), "highway", 10.0).close()
    assert not lock.exists()
    first.close()

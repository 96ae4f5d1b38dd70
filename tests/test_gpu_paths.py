"""The GPU paths are right by construction, checked without a GPU: metrics are all-reduced on the
device the process group's backend can reduce (NCCL: CUDA tensors only), and on CUDA the loader
reads with worker processes and pinned memory (README, Scale)."""
import os

import numpy as np
import pytest
import torch
from fakes import LearnableBackend, record_labelled

import e2e_course.learn.distributed as distributed
import e2e_course.learn.train as train_mod
from e2e_course.data.dataset import open_dataset
from e2e_course.data.loader import CUDA_WORKERS, LoaderSettings
from e2e_course.learn.distributed import Context, reduction_device
from e2e_course.learn.train import Frames, Session, TrainConfig, frame_inputs, preprocess_for, train

TWO = Context(rank=0, world=2, local_rank=0)


def test_the_reduction_device_follows_the_joined_group_backend(monkeypatch):
    monkeypatch.setattr(distributed.dist, "is_initialized", lambda: True)
    monkeypatch.setattr(distributed.dist, "get_backend", lambda: "nccl")
    assert reduction_device(TWO, torch.device("cuda", 1)) == torch.device("cuda", 1)
    monkeypatch.setattr(distributed.dist, "get_backend", lambda: "gloo")
    assert reduction_device(TWO, torch.device("cuda", 1)) == torch.device("cpu")
    assert reduction_device(TWO, "cpu") == torch.device("cpu")


def test_before_joining_it_is_the_backend_start_would_pick(monkeypatch):
    monkeypatch.setattr(distributed.dist, "is_initialized", lambda: False)
    assert distributed.BACKEND_FOR["cuda"] == "nccl"
    assert reduction_device(Context(), torch.device("cuda", 0)) == torch.device("cuda", 0)
    assert reduction_device(Context(), torch.device("cpu")) == torch.device("cpu")
    assert reduction_device(Context(), torch.device("mps")) == torch.device("cpu")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return record_labelled(tmp_path_factory.mktemp("gpu") / "d", LearnableBackend, 3, 12)


def test_training_reduces_every_metric_where_the_backend_says(data, tmp_path, monkeypatch):
    """A fake group: every sum over processes must be asked for on ``reduction_device(ctx, training device)``."""
    asked, real = [], train_mod.sum_all
    monkeypatch.setattr(train_mod, "reduction_device", lambda ctx, device: ("reduce on", torch.device(device).type))

    def spy(values, ctx, device):
        asked.append(device)
        return real(values, ctx, "cpu")
    monkeypatch.setattr(train_mod, "sum_all", spy)
    train(data, "pilotnet", tmp_path / "run", preset="quick", epochs=2, batch_size=16, progress=False, log=None)
    assert len(asked) == 4 and set(asked) == {("reduce on", "cpu")}        # train and val sums, 2 epochs


def test_loader_settings_on_cuda_and_cpu(monkeypatch):
    cuda = LoaderSettings.for_device("cuda")
    assert cuda.pin_memory and cuda.num_workers == min(CUDA_WORKERS, os.cpu_count() or 1) > 0
    cpu = LoaderSettings.for_device("cpu")
    assert not cpu.pin_memory and cpu.num_workers == 0
    assert LoaderSettings.for_device("cpu", num_workers=2).num_workers == 2          # --workers honoured
    assert LoaderSettings.for_device(torch.device("cuda", 1), num_workers=0).num_workers == 0
    assert TrainConfig().num_workers is None                                          # "auto" by default


def test_frame_inputs_feed_cuda_through_workers_and_pinned_memory(data, monkeypatch):
    """Both loaders of a CUDA run (training and validation) read as the README says."""
    seen = []
    monkeypatch.setattr(train_mod, "make_loader", lambda fd, **kw: seen.append(kw["settings"]) or [])
    ds = open_dataset(data)
    idx = np.arange(len(ds))
    frames = Frames(ds, idx[:20], idx[20:], preprocess_for("pilotnet", ds), None)
    model = torch.nn.Identity()
    inputs = frame_inputs(model, frames, TrainConfig(), Session(device=torch.device("cuda", 0), ctx=TWO))
    list(inputs.epoch(1))
    assert len(seen) == 2
    for s in seen:
        assert s.pin_memory and s.num_workers == min(CUDA_WORKERS, os.cpu_count() or 1)
        assert (s.rank, s.world) == (0, 2)
    frame_inputs(model, frames, TrainConfig(num_workers=1), Session(device=torch.device("cpu")))
    assert seen[-1].num_workers == 1 and not seen[-1].pin_memory

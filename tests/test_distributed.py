"""torchrun: 2 gloo processes train the same model one process would, and only rank 0 writes."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
from fakes import LearnableBackend, record_labelled

from e2e_course.learn.checkpoint import load_checkpoint

SCRIPT = Path(__file__).with_name("ddp_train.py")


def torchrun(n: int, data, out, timeout=300):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={n}", str(SCRIPT),
           str(data), str(out)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp")
    data = record_labelled(root / "data", LearnableBackend, episodes=4, steps=20)
    one, two = torchrun(1, data, root / "one"), torchrun(2, data, root / "two")
    assert one.returncode == 0, one.stderr[-2000:]
    assert two.returncode == 0, two.stderr[-2000:]
    return root, one, two


def test_two_processes_follow_the_one_process_loss_curve(runs):
    root, _, _ = runs
    h1 = json.loads((root / "one" / "history.json").read_text())
    h2 = json.loads((root / "two" / "history.json").read_text())
    assert h2["info"]["processes"] == 2 and h1["info"]["processes"] == 1
    for a, b in zip(h1["epochs"], h2["epochs"]):
        assert b["train_loss"] == pytest.approx(a["train_loss"], rel=1e-3)     # the stated tolerance
        assert b["val_loss"] == pytest.approx(a["val_loss"], rel=1e-3)
    assert load_checkpoint(root / "two" / "best.pt")["meta"]["epoch"] in (1, 2)


def test_only_rank_zero_logs_and_writes(runs):
    root, _, two = runs
    assert two.stdout.count("epoch 1/2:") == 1                 # one log line per epoch, from rank 0
    names = sorted(p.name for p in (root / "two").iterdir())
    assert names == ["best.pt", "history.csv", "history.json", "last.pt"]


def test_a_missing_rendezvous_is_torchs_error_not_a_hang(tmp_path):
    env = {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0", "PATH": "/usr/bin:/bin"}
    code = "from e2e_course.learn.distributed import context, start; import torch; start(context(), torch.device('cpu'))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode != 0 and "MASTER_ADDR" in r.stderr

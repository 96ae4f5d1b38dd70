"""Trains a small PilotNet for tests/test_distributed.py; run by torchrun with 1 or 2 processes."""
import sys

import torch

from e2e_course.learn.train import train

if __name__ == "__main__":
    data, out = sys.argv[1], sys.argv[2]
    torch.set_num_threads(1)
    train(data, "pilotnet", out, preset="quick", epochs=2, batch_size=16, patience=5, progress=False, log=print,
          model_config={"normalize": "none"}, balance=None)

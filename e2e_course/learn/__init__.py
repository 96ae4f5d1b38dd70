"""Networks and their training: PilotNet, the ImageNet backbones and their weights, checkpoints,
cached features, the training loop, distributed training (notebook 03)."""

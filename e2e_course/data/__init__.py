"""Frames and labels on disk and on their way into a network: the dataset format, balancing,
augmentation, the one pre-processing function, the training loader (notebook 02)."""

"""Experiments that chain the stages: the main pipeline and the paper's Fig. 9 data iterations
(notebooks 00 and 04)."""

"""Why it steers: saliency methods (VisualBackProp, Grad-CAM, occlusion) and the course-level maps
and their sanity checks (notebook 06)."""

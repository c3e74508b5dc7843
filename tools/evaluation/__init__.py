"""Evaluation: the segmentation scored against the simulated truth (segeval), another sonar's
recorded frames segmented (frames), and labelled sets exported and scored (labelled)."""

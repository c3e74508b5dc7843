"""Evaluation: the segmentation scored against the simulated truth (segeval), another sonar's
recorded frames segmented (frames), labelled sets exported and scored (labelled), and the
speed of every part against its target (bench)."""

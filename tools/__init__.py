"""Command-line tools: the simulation launcher, studies, benchmarks."""

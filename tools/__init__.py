"""The `sonarnav` command (cli) and the work it serves, a room each: running missions
(running), the paper's and the safety studies (studies), scoring and benchmarks
(evaluation), and field work on the boat and the shore station (field)."""

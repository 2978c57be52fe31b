"""The tools around the nodes: the graph harness, the experiment, the fault drills and
the benchmark (docs/architecture.md)."""

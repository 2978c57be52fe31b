"""`fault_drill`: faults injected into the running graph, and the chaos drill."""

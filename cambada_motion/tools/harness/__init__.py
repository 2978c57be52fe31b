"""The graph harness: start the nodes as processes (launcher), talk to them (probe),
record bags (recorder) and drive a simulated clock (clock)."""

"""`benchmark`: the per-stage costs, the hops, the rates, a team, the start-up."""

"""`experiment`: the paper's experiments through the real node graph."""

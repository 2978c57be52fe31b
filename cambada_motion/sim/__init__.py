"""Running the real node graph on this machine: process launcher, probes, recorder, experiments."""

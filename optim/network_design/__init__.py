"""Designing a metrology network: where its stations stand, under the lab's sight lines and
Baarda's reliability floors (the thesis's design of experiments, carried to the network)."""

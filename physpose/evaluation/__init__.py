"""Evaluations that run the nodes' own code in lockstep on generated data (above the nodes, beside the CLI)."""

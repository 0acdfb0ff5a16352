"""Talking to the graph from outside it: bring it up (graph.py), wait on it (watch.py), call it
(console.py), on the DDS domain of environment.py. Shared by the CLI, the tools and the tests."""

"""Command-line tools: the demo, the benchmarks, the paper report and the entry points of the others.

May import every layer.
"""

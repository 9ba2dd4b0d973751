"""The benchmarks (run as scripts, e.g. `python bench/node_bench.py`) and what they share;
with the repository root on sys.path their modules import as ``bench.<name>``."""

"""Performance benchmarks (not tests). ``python -m bench [NAME ...]`` writes docs/benchmarks.md."""

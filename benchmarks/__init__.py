"""Speed and accuracy benchmarks (not tests). Run all with ``python -m benchmarks``,
one with ``python -m benchmarks NAME`` (module ``benchmarks/bench_NAME.py``)."""

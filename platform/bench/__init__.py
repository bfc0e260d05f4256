"""Benchmarks: `python -m platform.bench {env,train,learn} ...`; each prints one JSON object last."""

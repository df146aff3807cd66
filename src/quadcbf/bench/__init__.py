"""Benchmarks of quadcbf against its peers: closed loop, safety filter, minimum snap, paper command.

Entry points: `quadcbf.bench.suite.run_benchmarks` (a JSON-serialisable results dict) and
`quadcbf.bench.report.format_table` (the Markdown tables of docs/benchmarks.md).
"""

"""What came out: per-query metrics, the results store, aggregates with confidence intervals.
"""

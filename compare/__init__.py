"""The comparison layer: suites, the runner, metrics, the results store, reports and the CLI."""

"""How it runs: the runner's tasks, the executors (local processes, Ray) and what runs inside a worker.
"""

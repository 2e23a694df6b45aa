"""What is measured: suites (the maps and queries every planner of a run shares), query sampling, the map modes,
and the sources of maps behind ``--suite`` (generators, expert datasets, MovingAI scenario files, real sites),
plus the navigation scenario of a rover that discovers its map while it drives.
"""

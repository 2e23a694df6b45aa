"""OMPL's sampling-based planners behind the Planner contract, each solve in a fresh OMPL process.

* :mod:`.planners` -- the planner classes (this process);
* :mod:`.process` -- starting the OMPL processes and talking to them (this process);
* :mod:`.protocol` -- the messages both sides exchange;
* :mod:`.server` and :mod:`.worker` -- what runs in the OMPL process: the fork
  server, and the grid as an OMPL space with the solves;
* :mod:`.continuous` -- the compiled point and motion checks the worker's space uses.
"""

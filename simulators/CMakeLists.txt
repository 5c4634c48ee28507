# simulators/: the simulated cell (issue 5). Nothing is built here yet.

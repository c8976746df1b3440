description: the simulator alone, holding the §5 initial grasp (no controller; for tests and a quick look)
nodes:
  simulator:

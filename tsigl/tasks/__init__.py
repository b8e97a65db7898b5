"""Tasks: the FTODG controller in the simulator, initial grasps, skills 1-3, rewards and the registry."""

"""MCTS with a learned model: search over the robot's goals, planned with a person forecast
(HINN, constant velocity, or the simulator's), a model of the navigation stack and the
robot's lidar. ``config`` holds the settings, ``tree`` the search, ``models`` the planning
model, ``policy`` the ``mcts``, ``mcts-cv`` and ``mcts-oracle`` policies."""

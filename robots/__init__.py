"""Robot model sources shipped with qpreach.

- ``human23``: the parametric 23-DOF seated virtual human (generator, anthropometric data, generated URDF).
- ``example_robots.toml``: which example-robot-data URDFs ``qpreach.load_robot`` knows by name, with their
  rest postures and end-effector frames.
"""

__all__: list[str] = []  # data and the human23 generator module; nothing re-exported

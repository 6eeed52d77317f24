"""Floor 2, the model: parameters, situations, gravity, tethers, equations of motion and
initial conditions (docs/model.md §1–§5), as pure functions of the state in the internal
L0 unit. Knows nothing of solvers."""

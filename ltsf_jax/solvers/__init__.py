"""Floor 3, the solvers: `RunOptions`, the diffrax path for single trajectories, the batched
diagnostics-only loop (its state layouts, steppers and compile options), batches over
chunks and devices, and the event/restart engine of the section analyses."""

"""Floor 1, control elements below both the orbit's model and the ground testbed: the
pulse-width pulse-frequency modulator of on/off thrusters (docs/model.md §8), hard and
differentiable. Knows nothing of the formation."""

"""Floor 4, the analyses: motion classes, domain sweeps and their dataset schema, critical
spin rates (bisection, gradient, sensitivities, boundary curves), Poincaré maps,
periodic orbits and chaos indicators (docs/model.md §6, §7)."""

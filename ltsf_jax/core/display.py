"""How parameter and option records print."""

from __future__ import annotations

import dataclasses


def fields_repr(self) -> str:
    """``Name(field=value, ...)`` with every field, defaults included.

    Used as ``__repr__`` of the project's parameter and option modules: equinox's own repr
    leaves fields at their default out, so ``FormationParams()`` would show no value.
    """
    items = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self) if f.repr)
    return f"{type(self).__name__}({items})"

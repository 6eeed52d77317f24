"""How parameter and option records print."""

from __future__ import annotations

import dataclasses


def fields_repr(record) -> str:
    """``Name(field=value, ...)`` with every field, defaults included.

    Used as ``__repr__`` of the project's parameter and option modules: equinox's own repr
    leaves fields at their default out, so ``FormationParams()`` would show no value.
    """
    items = ", ".join(f"{f.name}={getattr(record, f.name)!r}" for f in dataclasses.fields(record) if f.repr)
    return f"{type(record).__name__}({items})"

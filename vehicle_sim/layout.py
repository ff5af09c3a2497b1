"""Typed bundles for compiled code: one definition of each bundle's fields, shapes and defaults.

Theory of operation: a bundle is a ``typing.NamedTuple`` whose fields are annotated
``Annotated[np.ndarray, Field(shape, dtype, fill, doc)]``. numba takes such a tuple as one
argument (a heterogeneous named tuple of arrays and scalars), so a compiled function reads
``s.pos[i, 0]`` instead of the 39th positional array. :func:`allocate` derives every array from
the annotations, so adding a state variable is one line in the class. Shapes name their
dimensions with strings (``"N"`` aircraft, ``"N1"`` = N + 1, ``"C"`` a capacity, ...) resolved
from the keyword arguments of :func:`allocate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar, get_type_hints

import numpy as np

__all__ = ["Field", "allocate", "fields_of"]

T = TypeVar("T")


@dataclass(frozen=True)
class Field:
    """Layout of one bundle field.

    Attributes:
        shape: dimensions; strings are named sizes given to :func:`allocate`, ints are fixed.
        dtype: numpy dtype.
        fill: initial value of every element.
        doc: meaning and unit.
    """

    shape: tuple[str | int, ...]
    dtype: Any = np.float64
    fill: float | bool | int = 0.0
    doc: str = ""


def fields_of(cls: type) -> dict[str, Field]:
    """The :class:`Field` annotations of bundle class ``cls``, in field order (scalars omitted)."""
    hints = get_type_hints(cls, include_extras=True)
    out: dict[str, Field] = {}
    for name in cls._fields:  # type: ignore[attr-defined]
        meta = getattr(hints[name], "__metadata__", ())
        for m in meta:
            if isinstance(m, Field):
                out[name] = m
    return out


def allocate(cls: type[T], dims: dict[str, int], **given: Any) -> T:
    """Build bundle ``cls`` with fresh arrays from its annotations.

    Args:
        cls: the NamedTuple bundle class.
        dims: sizes of the named dimensions (e.g. ``{"N": 360, "N1": 361}``).
        **given: values for fields that are scalars or that the caller supplies (arrays are
            converted to the field's dtype and checked against its shape).

    Returns:
        The bundle.

    Raises:
        ValueError: a supplied array has the wrong shape, or a scalar field is missing.
    """
    lay = fields_of(cls)
    vals: dict[str, Any] = {}
    for name in cls._fields:  # type: ignore[attr-defined]
        f = lay.get(name)
        if f is None:
            if name not in given:
                raise ValueError(f"{cls.__name__}.{name} is a scalar and must be given")
            vals[name] = given[name]
            continue
        shape = tuple(dims[d] if isinstance(d, str) else d for d in f.shape)
        if name in given:
            a = np.array(given[name], dtype=f.dtype, order="C")  # always a copy: fields never alias
            if a.shape != shape:
                raise ValueError(f"{cls.__name__}.{name}: shape {a.shape}, expected {shape}")
            vals[name] = a
        else:
            vals[name] = np.full(shape, f.fill, dtype=f.dtype)
    return cls(**vals)

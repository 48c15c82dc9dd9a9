"""One immutability, pickling and ``replace`` mechanism for every recede object (controllers and values).

Frozen   the base class: ``__setattr__``/``__delattr__`` raise AttributeError (each class words its message in
         ``_immutable``); pickling, ``copy`` and ``replace(**changes)`` rebuild the object from its constructor
         arguments.

Where the constructor arguments come from (one of, per class):
- recorded: the default. ``__init_subclass__`` wraps the class's own ``__init__``: unknown keywords raise
  UnknownParameterError with a suggestion, missing ones MissingParameterError, and the bound arguments
  (defaults applied) are stored in ``_params`` before the body runs (by the outermost ``__init__`` only, so a
  subclass calling ``super().__init__`` keeps its own arguments).
- read back: a class whose attributes give back its arguments names them in ``_fields`` (or is a frozen
  dataclass: its fields). Nothing is recorded (no cost at construction, no reference to the caller's arrays),
  and objects built by routes that bypass ``__init__`` (``cls.__new__`` plus fields) pickle and replace too.
- stored fields: a class whose construction is too expensive to redo returns the fields to pickle from
  ``_portable_fields()``; unpickling then restores them without running ``__init__``.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import operator
import warnings
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Self

import numpy as np

from ._validate import reject_missing, reject_unknown_keywords
from .errors import InvalidParameterError, RecedeWarning

__all__ = ["Frozen", "rebuild", "restore", "slot_values", "view"]


def rebuild(cls: type, params: Mapping[str, Any]) -> Any:
    """``cls(**params)``: how a Frozen object is unpickled (it travels as its constructor arguments). The
    warnings its construction gave the first time are not repeated."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        return cls(**params)


def restore(cls: type, fields: Mapping[str, Any]) -> Any:
    """An object of ``cls`` from its stored fields (``__init__`` is not run)."""
    obj: Any = object.__new__(cls)
    for name, value in fields.items():
        object.__setattr__(obj, name, value)
    return obj


def slot_values(obj: Any) -> dict[str, Any]:
    """The values of every set slot of ``obj`` (its whole class hierarchy, the recorded arguments too)."""
    names = [n for cls in type(obj).__mro__ for n in cls.__dict__.get("__slots__", ())]
    return {n: getattr(obj, n) for n in names if hasattr(obj, n)}


def view(attr: str, doc: str) -> Any:
    """A read-only attribute returning ``self.<attr>``, declared with its type in the class body:
    ``A: FloatArray = view("_A", "Halfspace normals, shape (m, dim).")`` (a property whose getter is C code)."""
    return property(operator.attrgetter(attr), doc=doc)


def _recording(cls: type, init: Callable[..., None]) -> Callable[..., None]:
    """``init`` with unknown keywords rejected, missing ones named, and the arguments recorded in ``_params``."""
    signature = inspect.signature(init)
    names = [p.name for p in signature.parameters.values()][1:]
    allowed = frozenset(p.name for p in signature.parameters.values()
                        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)) - {"self"}
    owner = cls.__name__

    @functools.wraps(init)
    def __init__(self: Frozen, *args: Any, **kwargs: Any) -> None:
        if type(self).__init__ is not __init__:  # a subclass's __init__ calling ours: it recorded its own
            init(self, *args, **kwargs)
            return
        if not allowed.issuperset(kwargs):
            reject_unknown_keywords(owner, {k: v for k, v in kwargs.items() if k not in allowed}, allowed)
        try:
            bound = signature.bind(self, *args, **kwargs)
        except TypeError:
            reject_missing(owner, signature, (self, *args), kwargs)
            raise
        bound.apply_defaults()
        params = {name: bound.arguments[name] for name in names if name in bound.arguments}
        object.__setattr__(self, "_params", params)
        self._begin(params)
        init(self, *args, **kwargs)
        self._end()

    return __init__


def _self_copy(self: Any) -> Any:
    return self


def _self_deepcopy(self: Any, memo: Any) -> Any:
    return self


class Frozen:
    """The base of every immutable recede object; see the module docstring.

    A subclass sets ``__slots__``, stores its fields during construction with ``_set`` (or
    ``object.__setattr__``), and chooses where its constructor arguments come from (recorded by default,
    ``_fields``, or ``_portable_fields``). It gets: the immutability guard, pickling, ``copy``/``deepcopy``
    (rebuilt, or the object itself with ``_shared_copies``) and ``replace(**changes)``.
    """

    __slots__ = ("_params",)
    _params: dict[str, Any]

    #: The message of ``__setattr__``'s AttributeError: ``{cls}`` is the class name, ``{name}`` the attribute.
    _immutable: ClassVar[str] = "{cls} is immutable."
    #: The message of ``__delattr__``'s AttributeError (None: the same as ``_immutable``).
    _immutable_delete: ClassVar[str | None] = None
    #: Attributes that give back the constructor arguments, by parameter name (None: the arguments are
    #: recorded at construction; a frozen dataclass reads its fields).
    _fields: ClassVar[tuple[str, ...] | None] = None
    #: True: ``copy.copy`` and ``copy.deepcopy`` return the object itself (it holds nothing mutable).
    _shared_copies: ClassVar[bool] = False
    #: The constructor argument holding an inner Frozen object that takes the ``replace`` keywords this class
    #: does not (``empc.replace(horizon=7)`` builds ``ExplicitMPC(mpc.replace(horizon=7), ...)``); None: no such.
    _replace_through: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None and cls.__dict__.get("_fields", cls._fields) is None:
            cls.__init__ = _recording(cls, init)  # type: ignore[method-assign]
        if cls._shared_copies:
            cls.__copy__ = _self_copy  # type: ignore[attr-defined]
            cls.__deepcopy__ = _self_deepcopy  # type: ignore[attr-defined]

    # -- construction ---------------------------------------------------------------------------------
    def _set(self, **fields: Any) -> None:
        """Store fields during construction; arrays become read-only."""
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    def _record(self, **arguments: Any) -> None:
        """During construction, replace recorded constructor arguments by the values they were read as (a
        python-control model by its LinearSystem), so that pickling, ``replace`` and ``params`` use those."""
        params = getattr(self, "_params", None)
        if params is not None:
            params.update({name: value for name, value in arguments.items() if name in params})

    def _begin(self, params: dict[str, Any]) -> None:
        """Run on the recorded arguments before the ``__init__`` body (Controller sets its failure policy)."""

    def _end(self) -> None:
        """Run after the ``__init__`` body (Controller builds its per-loop memory)."""

    # -- immutability --------------------------------------------------------------------------------
    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(self._immutable.format(cls=type(self).__name__, name=name))

    def __delattr__(self, name: str) -> None:
        text = self._immutable_delete if self._immutable_delete is not None else self._immutable
        raise AttributeError(text.format(cls=type(self).__name__, name=name))

    # -- the constructor arguments -------------------------------------------------------------------
    def _arguments(self) -> dict[str, Any]:
        """The constructor arguments that rebuild this object (recorded, or read back from ``_fields``)."""
        names = self._fields
        if names is None and dataclasses.is_dataclass(self):
            names = tuple(f.name for f in dataclasses.fields(self) if f.init)
        if names is not None:
            return {name: getattr(self, name) for name in names}
        try:
            return self._params
        except AttributeError:
            raise InvalidParameterError(
                f"This {type(self).__name__} was not built by its constructor, so it has no arguments to rebuild "
                "it from; build a new one.") from None

    def _portable_fields(self) -> dict[str, Any] | None:
        """Fields to pickle instead of the arguments (for objects whose construction is expensive, or that
        keep what they computed); default None: pickled as the constructor arguments."""
        return None

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the constructor arguments (unpickling rebuilds a fresh object), unless the class keeps
        what it computed (``_portable_fields``)."""
        fields = self._portable_fields()
        if fields is not None:
            return restore, (type(self), fields)
        return rebuild, (type(self), self._arguments())

    def replace(self, **changes: Any) -> Self:
        """A new object with some constructor arguments changed (the others as they are).

        Parameters
        ----------
        **changes
            Constructor arguments to change; with ``_replace_through``, the inner object's arguments too (they
            go to its ``replace``).

        Returns
        -------
        The new object (controllers start with a fresh per-loop state).
        """
        params, through = self._arguments(), self._replace_through
        unknown = {k: v for k, v in changes.items() if k not in params}
        if unknown and through is not None:
            own = {k: v for k, v in changes.items() if k not in unknown}
            inner = own.get(through, params[through])
            if isinstance(inner, Frozen):  # an unknown name raises UnknownParameterError in its replace
                return type(self)(**{**params, **self._replace_kept(), **own, through: inner.replace(**unknown)})
            type(self)(**{**params, **own})  # the constructor names the bad inner argument
        if unknown:
            reject_unknown_keywords(f"{type(self).__name__}.replace", unknown, params)
        return type(self)(**{**params, **changes})

    def _replace_kept(self) -> dict[str, Any]:
        """Arguments held at the values in force when ``replace`` changes the inner object's design (default
        none; ScaledMPC keeps its scale factors)."""
        return {}


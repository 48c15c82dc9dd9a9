"""The one immutability, pickling and replace mechanism (recede._frozen.Frozen) and its use by every class."""

import ast
import copy
import dataclasses
import pickle
import warnings
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

import recede as rc
from recede._frozen import Frozen
from recede.errors import InvalidParameterError, MissingParameterError, RecedeWarning, UnknownParameterError

SRC = Path(__file__).resolve().parents[1] / "src" / "recede"
#: What only the base may define: the guard, the reducers, the copy hooks and ``replace``.
OWNED = {"__setattr__", "__delattr__", "__reduce__", "__reduce_ex__", "__copy__", "__deepcopy__", "__getstate__",
         "replace"}
#: Files other engineers own that still hold one (reported to the lead): name -> file.
OWNED_ELSEWHERE = {("sim/_result.py", "SimulationResult", "__setstate__")}


def class_definitions(root: Path = SRC):
    """``(file, class, name)`` for every method or class attribute in OWNED that a class body defines."""
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if not isinstance(node, ast.ClassDef):
                continue
            for item in node.body:
                names = []
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    names = [item.name]
                elif isinstance(item, ast.Assign):
                    names = [t.id for t in item.targets if isinstance(t, ast.Name)]
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    names = [item.target.id]
                for name in names:
                    if name in OWNED | {"__setstate__"}:
                        yield str(path.relative_to(root)), node.name, name


def test_only_the_base_defines_the_guard_the_reducers_and_replace():
    found = {entry for entry in class_definitions() if entry[:2] != ("_frozen.py", "Frozen")}
    assert found <= OWNED_ELSEWHERE, sorted(found - OWNED_ELSEWHERE)


def test_the_scan_finds_each_form(tmp_path):
    (tmp_path / "_m.py").write_text(
        "class A:\n    def __reduce__(self):\n        return 1\n"
        "class B:\n    __setattr__ = object.__setattr__\n"
        "class C:\n    def replace(self, **c):\n        return self\n"
        "def replace(x):\n    return x\n")
    assert {entry[1:] for entry in class_definitions(tmp_path)} == {
        ("A", "__reduce__"), ("B", "__setattr__"), ("C", "replace")}


# -- the mechanism itself ------------------------------------------------------------------------------
class Recorded(Frozen):
    """A toy value class whose constructor arguments are recorded."""

    __slots__ = ("a", "b", "total")
    _immutable = "{cls} is immutable; cannot set {name!r}."
    _immutable_delete = "{cls}: cannot delete {name!r}."

    def __init__(self, a: Any, b: Any = 2, *, c: Any = None) -> None:
        self._set(a=np.array(a, dtype=float), b=b, total=float(np.sum(a)) + b)


class Longer(Recorded):
    """A subclass whose own arguments are recorded, not those it passes to ``super().__init__``."""

    __slots__ = ("d",)

    def __init__(self, d: Any, a: Any = (1.0,)) -> None:
        super().__init__(a, b=10)
        self._set(d=d)


class ReadBack(Frozen):
    """A toy value class that reads its arguments back from its attributes."""

    __slots__ = ("x", "y", "_cache")
    _fields = ("x", "y")
    _shared_copies = True

    def __init__(self, x: Any, y: Any = None) -> None:
        self._set(x=np.array(x, dtype=float), y=y, _cache={})


class Stored(Frozen):
    """Pickles what it computed."""

    __slots__ = ("n", "table")

    def __init__(self, n: int) -> None:
        self._set(n=n, table=np.arange(n) ** 2)

    def _portable_fields(self):
        return {"n": self.n, "table": self.table, "_params": self._params}


class Outer(Frozen):
    """Holds an inner Frozen object that takes the replace keywords Outer does not."""

    __slots__ = ("inner", "scale")
    _replace_through: ClassVar[str] = "inner"

    def __init__(self, inner: Recorded, scale: float = 1.0) -> None:
        self._set(inner=inner, scale=scale)


@dataclasses.dataclass(frozen=True, eq=False)
class Record(Frozen):
    __slots__ = ("p", "q")
    p: Any
    q: Any


def test_recorded_arguments_rebuild_pickle_and_replace():
    obj = Recorded([1.0, 2.0], c="k")
    assert obj._params == {"a": [1.0, 2.0], "b": 2, "c": "k"}  # as given, defaults applied, in signature order
    back = pickle.loads(pickle.dumps(obj))
    assert type(back) is Recorded and back is not obj and back.total == obj.total and back._params == obj._params
    other = obj.replace(b=5)
    assert other.total == 8.0 and obj.total == 5.0 and other._params["c"] == "k"
    assert copy.copy(obj) is not obj and copy.deepcopy(obj).total == obj.total
    with pytest.raises(UnknownParameterError, match=r"Recorded.replace got unknown keyword argument\(s\) 'bb'.*"
                                                    r"Did you mean 'b'\?"):
        obj.replace(bb=1)
    with pytest.raises(UnknownParameterError, match=r"^Recorded got unknown keyword argument\(s\) 'cc'"):
        Recorded(1.0, cc=1)
    with pytest.raises(MissingParameterError, match="Recorded needs the argument\\(s\\) 'a'"):
        Recorded()


def test_the_guard_words_each_class_message():
    obj = Recorded(1.0)
    with pytest.raises(AttributeError, match=r"^Recorded is immutable; cannot set 'a'\.$"):
        obj.a = 2.0
    with pytest.raises(AttributeError, match=r"^Recorded: cannot delete 'b'\.$"):
        del obj.b
    with pytest.raises(AttributeError, match="^ReadBack is immutable.$"):
        ReadBack(1.0).z = 1  # the base's words; no stray attribute either
    with pytest.raises(AttributeError, match="^ReadBack is immutable.$"):
        del ReadBack(1.0).x
    assert obj.a.flags.writeable is False  # _set freezes arrays


def test_a_subclass_keeps_its_own_arguments():
    obj = Longer("d", a=(3.0,))
    assert obj._params == {"d": "d", "a": (3.0,)} and obj.total == 13.0
    back = pickle.loads(pickle.dumps(obj))
    assert type(back) is Longer and back.d == "d" and back.total == 13.0
    assert obj.replace(a=(4.0,)).total == 14.0


def test_read_back_arguments_and_shared_copies():
    given = np.array([1.0, 2.0])
    obj = ReadBack(given, y="y")
    assert not hasattr(obj, "_params")  # nothing recorded: no reference to the caller's array
    given[0] = 99.0  # the caller's array changes after construction: the object (and its pickle) do not
    back = pickle.loads(pickle.dumps(obj))
    np.testing.assert_array_equal(back.x, [1.0, 2.0])
    assert back.y == "y" and back._cache == {} and back is not obj
    assert copy.copy(obj) is obj and copy.deepcopy(obj) is obj
    np.testing.assert_array_equal(obj.replace(y=None).x, [1.0, 2.0])
    with pytest.raises(UnknownParameterError, match="ReadBack.replace"):
        obj.replace(z=1)


def test_objects_built_past_init():
    made = object.__new__(ReadBack)  # an alternative constructor: fields only
    for name, value in (("x", np.ones(1)), ("y", 3), ("_cache", {})):
        object.__setattr__(made, name, value)
    assert pickle.loads(pickle.dumps(made)).y == 3 and made.replace(y=4).y == 4
    bare = object.__new__(Recorded)  # a recorded class built past its constructor has nothing to rebuild from
    with pytest.raises(InvalidParameterError, match="not built by its constructor"):
        bare.replace(b=1)


def test_portable_fields_are_restored_without_init():
    obj = Stored(4)
    back = pickle.loads(pickle.dumps(obj))
    np.testing.assert_array_equal(back.table, [0, 1, 4, 9])
    assert back.replace(n=2).table.tolist() == [0, 1]  # the arguments travelled too


def test_replace_through_an_inner_object():
    outer = Outer(Recorded(1.0), scale=2.0)
    changed = outer.replace(b=7, scale=3.0)  # b is the inner object's argument
    assert changed.inner.total == 8.0 and changed.scale == 3.0 and outer.inner.total == 3.0
    with pytest.raises(UnknownParameterError, match="Recorded.replace"):
        outer.replace(nothing=1)


def test_a_frozen_dataclass_travels_as_its_fields():
    rec = Record(np.arange(3), "q")
    back = pickle.loads(pickle.dumps(rec))
    np.testing.assert_array_equal(back.p, [0, 1, 2])
    assert back.q == "q" and rec.replace(q="r").q == "r"
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.q = "s"


def test_unpickling_does_not_repeat_construction_warnings():
    class Warns(Frozen):
        __slots__ = ("v",)

        def __init__(self, v: float) -> None:
            warnings.warn("risky", RecedeWarning)
            self._set(v=v)

    with pytest.warns(RecedeWarning):
        obj = Warns(1.0)
    from recede._frozen import rebuild

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rebuild(*obj.__reduce__()[1]).v == 1.0


# -- every class that uses it ------------------------------------------------------------------------------
def _double_integrator():
    return rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)


def _pendulum(x, u):
    return np.array([x[1], -np.sin(x[0]) + u[0]])


def _features(x):
    return np.array([[x[0]], [0.0]])


def _instances():
    from recede import control, estimation, qp, sets, systems
    from recede.mpc import stochastic

    plant = _double_integrator()
    box = rc.Box([-1.0, -2.0], [1.0, 2.0])
    poly = rc.Polytope([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]], [1.0, 1.0, 1.0])
    pwa = rc.PWASystem([np.eye(2), 0.5 * np.eye(2)], [np.ones((2, 1))] * 2,
                       [rc.Box([-1, -1], [0, 1]), rc.Box([0, -1], [1, 1])])
    problem = qp.MIQP(np.eye(2), [1.0, -1.0], np.ones((1, 2)), [-1.0], [1.0], binary=[0])
    quad = systems.QuadraticOverLinear([1.0, 0.0], 0.5, [0.0, 1.0], 2.0)
    return {
        "Polytope": poly, "Box": box, "Polytope._irredundant": poly.minimal(),
        "Zonotope": sets.Zonotope([0.0, 1.0], [[1.0, 0.5], [0.0, 1.0]]),
        "Ellipsoid": sets.Ellipsoid.from_level_set(np.diag([2.0, 1.0]), 3.0),
        "LinearSystem": rc.LinearSystem(np.eye(2), np.ones((2, 1)), dt=0.5, names={"u": ["force"]}),
        "LinearSystem.from_continuous": rc.LinearSystem.from_continuous([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]],
                                                                        dt=0.1),
        "PWASystem": pwa, "MLDSystem": pwa.to_mld(rc.Box([-2, -2, -1], [2, 2, 1])),
        "LogicRows": systems.implication(0, [[1.0, 0.0]], [0.5], rc.Box([-1, -1], [1, 1]), n_delta=1),
        "NonlinearSystem": rc.NonlinearSystem(_pendulum, 2, 1, dt=0.1),
        "QuadraticOverLinear": quad,
        "DCCombination": systems.DCCombination([quad, quad], [1.0, -0.5]),
        "DCDynamics": systems.DCDynamics(np.eye(2), np.ones((2, 1))),
        "KalmanFilter": estimation.KalmanFilter(plant, np.eye(2), 0.1, x0=[1.0, 0.0]),
        "SteadyStateKalmanFilter": estimation.SteadyStateKalmanFilter(plant, np.eye(2), 0.1),
        "LuenbergerObserver": estimation.LuenbergerObserver(plant, poles=[0.5, 0.4]),
        "DisturbanceModel": estimation.DisturbanceModel(np.zeros((2, 1)), np.ones((1, 1))),
        "output_disturbance_model": estimation.output_disturbance_model(plant),
        "RLS": estimation.RLS(2, forgetting=0.98, reset=1.0),
        "BayesianRLS": estimation.BayesianRLS(2, prior_covariance=2.0, noise_covariance=0.3),
        "SetMembershipEstimator": estimation.SetMembershipEstimator(rc.Box([-1.0], [1.0]), rc.Box([-0.1], [0.1]),
                                                                    directions=[[2.0]]),
        "MRAC": control.MRAC(1.0, 2.0, 0.5, rule="mit"),
        "L1AdaptiveController": control.L1AdaptiveController(-np.eye(2), [1.0, 1.0], adaptation_rate=100.0,
                                                             bandwidth=10.0, theta_bound=2.0),
        "StateFeedbackMRAC": control.StateFeedbackMRAC(-np.eye(2), [1.0, 1.0], adaptation_rate=10.0,
                                                       theta_bound=2.0, epsilon=0.2),
        "MIQP": problem,
        "MIQPSolver": qp.MIQPSolver(problem, "bnb", {"max_nodes": 50}),
        "Weights": rc.Weights(y=1.0, u=[[0.1]], terminal="lqr"),
        "Constraints": rc.Constraints(u=(-1, 1), y=([-1.0], [1.0]), soft={"y": {"rho": 10.0, "v_min": 0.5}},
                                      terminal_set=box),
        "Gaussian": stochastic.Gaussian([0.0, 1.0], np.diag([1.0, 0.0])),
        "Empirical": stochastic.Empirical(np.arange(6.0).reshape(3, 2)),
        "ParametricQP": rc.LinearMPC(plant, 3, weights=rc.Weights(y=1.0, u=0.1)).export().qp,
    }


INSTANCES = _instances()
#: Fields that are caches or solver workspaces, not part of the value.
SKIPPED = {"_cache", "_feasibility", "_impl", "_F", "_h", "_sym", "_jac", "_out_jac", "_keep", "phi"}


def same(a, b, path="") -> None:
    """Assert that ``a`` and ``b`` hold the same value (arrays exactly, Frozen objects field by field)."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, Frozen):
        from recede._frozen import slot_values

        mine, theirs = slot_values(a), slot_values(b)
        assert set(mine) - {"_params"} == set(theirs) - {"_params"}, path
        for name in set(mine) - SKIPPED - {"_params"}:
            same(mine[name], theirs[name], f"{path}.{name}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            same(a[key], b[key], f"{path}[{key!r}]")
    elif callable(a) and not isinstance(a, type):
        assert a is b or getattr(a, "__qualname__", None) == getattr(b, "__qualname__", None), path
    else:
        assert a == b, path


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_each_class_pickles_copies_and_replaces_to_the_same_value(name):
    obj = INSTANCES[name]
    assert isinstance(obj, Frozen)
    back = pickle.loads(pickle.dumps(obj))
    same(obj, back, name)
    assert repr(back) == repr(obj)
    if name != "output_disturbance_model":  # built past its constructor: see below
        same(obj, obj.replace(), name)
    same(obj, copy.deepcopy(obj), name)
    with pytest.raises(AttributeError):
        obj.some_field = 1


def test_alternative_constructors_keep_what_they_built():
    integrators = INSTANCES["output_disturbance_model"]
    back = pickle.loads(pickle.dumps(integrators))
    assert back.channels == integrators.channels and back.names == integrators.names
    with pytest.raises(InvalidParameterError, match="not built by its constructor"):
        integrators.replace(names=("a",))  # built past the constructor, with its own channel words
    continuous = INSTANCES["LinearSystem.from_continuous"]
    slower = continuous.replace(dt=0.2)  # its discretised matrices, read back, with another dt
    np.testing.assert_array_equal(slower.A, continuous.A)  # (two statements: the first returns None)
    np.testing.assert_array_equal(slower.B, continuous.B)
    assert slower.dt == 0.2
    box = INSTANCES["Box"]
    assert box.replace(hi=[3.0, 3.0]).hi.tolist() == [3.0, 3.0] and copy.copy(box) is box


def test_behaviour_kept_where_it_was_special():
    bayes = INSTANCES["BayesianRLS"]
    assert pickle.loads(pickle.dumps(bayes))._scalar_noise is True  # its scalar noise travels as given
    solver = INSTANCES["MIQPSolver"]
    assert pickle.loads(pickle.dumps(solver))._params["options"] == {"max_nodes": 50}
    weights = INSTANCES["Weights"]
    with pytest.raises(AttributeError, match=r"^Weights is immutable; use weights.replace\(...\) or build a new"):
        weights.y = 2.0
    with pytest.raises(AttributeError, match=r"^LinearSystem is immutable; cannot delete 'A'\.$"):
        del INSTANCES["LinearSystem"].A
    assert copy.copy(INSTANCES["Polytope"]) is INSTANCES["Polytope"]


def test_every_read_back_field_is_a_constructor_argument():
    import inspect

    import recede.mpc.explicit  # noqa: F401 (the classes register as subclasses on import)
    import recede.sim  # noqa: F401

    def subclasses(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from subclasses(sub)

    checked = 0
    for cls in subclasses(Frozen):
        if not cls.__module__.startswith("recede.") or cls.__dict__.get("_fields") is None:
            continue
        params = inspect.signature(cls.__init__).parameters
        assert set(cls._fields) <= set(params), cls
        assert all(isinstance(getattr(cls, name, None), property) or name in cls.__slots__ for name in cls._fields), cls
        checked += 1
    assert checked >= 15


def test_a_view_reads_its_attribute_is_read_only_and_keeps_its_doc():
    from recede._frozen import Frozen, view

    class Inner(Frozen):
        __slots__ = ("_n",)
        _fields = ("n",)
        n: int = view("_n", "The count.")

        def __init__(self, n: int) -> None:
            object.__setattr__(self, "_n", n)

    class Outer(Frozen):
        __slots__ = ("inner",)
        _fields = ("inner",)
        count: int = view("inner.n", "The inner count.")

        def __init__(self, inner: Inner) -> None:
            object.__setattr__(self, "inner", inner)

    outer = Outer(Inner(3))
    assert outer.count == 3 and outer.inner.n == 3
    assert Outer.count.__doc__ == "The inner count." and Inner.n.__doc__ == "The count."
    with pytest.raises(AttributeError):
        outer.count = 4

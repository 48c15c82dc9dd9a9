"""``import recede`` loads no heavy library; every public name still resolves (recede._lazy)."""

import importlib
import json
import subprocess
import sys
import types

import pytest

from recede._lazy import attach

HEAVY = ("casadi", "matplotlib", "clarabel", "cvxpy", "dask", "distributed", "scipy.signal", "scipy.optimize",
         "scipy.stats", "recede.examples", "recede.plot", "recede.mpc.nonlinear")
LAZY_PACKAGES = ("recede", "recede.mpc", "recede.systems", "recede.estimation")


def loaded_after(code: str) -> list[str]:
    """The HEAVY modules present in a fresh interpreter after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def test_import_recede_loads_no_heavy_library():
    assert loaded_after("import recede") == []


def test_a_linear_design_and_simulation_load_no_symbolic_or_plotting_library():
    code = ("import numpy as np, recede as rc\n"
            "plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)\n"
            "mpc = rc.LinearMPC(plant, horizon=5, constraints=rc.Constraints(u=(-1.0, 1.0)))\n"
            "rc.simulate(plant, mpc, np.array([3.0, 0.0]), steps=5)")
    assert loaded_after(code) == []


def test_plotting_loads_matplotlib_on_first_use():
    code = ("import numpy as np, recede as rc\n"
            "plant = rc.LinearSystem([[1.0]], [[1.0]], dt=1.0)\n"
            "rc.simulate(plant, rc.LinearMPC(plant, horizon=3), np.array([1.0]), steps=3).plot()")
    assert "matplotlib" in loaded_after("import matplotlib; matplotlib.use('Agg')\n" + code)


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_public_name_resolves_and_is_listed(package):
    module = importlib.import_module(package)
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    assert set(module.__all__) <= set(dir(module))
    namespace: dict = {}
    exec(f"from {package} import *", namespace)
    assert set(module.__all__) <= set(namespace)


def test_a_name_resolves_to_the_object_of_its_module():
    import recede as rc
    from recede.mpc.linear import LinearMPC
    from recede.sets import Polytope
    assert rc.LinearMPC is LinearMPC and rc.mpc.LinearMPC is LinearMPC and rc.Polytope is Polytope


def test_unknown_names_raise_attribute_error_naming_the_package():
    import recede as rc
    with pytest.raises(AttributeError, match="module 'recede' has no attribute 'LinearMCP'"):
        rc.LinearMCP  # noqa: B018
    with pytest.raises(AttributeError, match="module 'recede.mpc' has no attribute 'nope'"):
        rc.mpc.nope  # noqa: B018


def test_attach_refuses_a_name_listed_under_two_modules():
    with pytest.raises(ValueError, match="pkg: a public name is listed under two modules"):
        attach("pkg", {".a": ("X",), ".b": ("X", "Y")})


def test_attach_caches_a_resolved_name_in_the_package():
    package = types.ModuleType("lazy_probe")
    sys.modules["lazy_probe"] = package
    try:
        package.__getattr__, package.__dir__ = attach("lazy_probe", {"json": ("dumps",)}, submodules=())
        assert package.dumps is json.dumps and "dumps" in vars(package)
        assert "dumps" in package.__dir__()
    finally:
        del sys.modules["lazy_probe"]

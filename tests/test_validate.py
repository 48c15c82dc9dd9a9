"""The shared validation helpers: forms accepted, messages that name the argument."""

import re

import numpy as np
import pytest

from recede import _validate as v
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError


def test_as_matrix_promotes_and_checks_shape():
    assert v.as_matrix(2.0, "A").shape == (1, 1)
    assert v.as_matrix([1, 2], "C").shape == (1, 2)
    with pytest.raises(DimensionError, match=r"B of Plant must have shape \(nx, nu\) = \(2, any\); got shape \(3, 1\)"):
        v.as_matrix(np.ones((3, 1)), "B", owner="Plant", shape=(2, None), labels=("nx", "nu"))


@pytest.mark.parametrize("bad", [[[1, np.nan]], [[np.inf]]])
def test_as_matrix_rejects_non_finite(bad):
    with pytest.raises(InvalidParameterError, match="A must not contain NaN or infinite"):
        v.as_matrix(bad, "A")


def test_as_matrix_rejects_strings_and_ragged():
    with pytest.raises(InvalidParameterError, match="must be numeric"):
        v.as_matrix("abc", "A")
    with pytest.raises(InvalidParameterError, match="must be numeric"):
        v.as_matrix([[1, 2], [3]], "A")


@pytest.mark.parametrize("bad", [np.array([1.0 + 2.0j, 3.0]), 1.0 + 2.0j, np.complex128(1.0), [1.0 + 2.0j, 2.0]])
def test_complex_input_is_refused_naming_the_argument(bad):
    # a complex array used to pass with its imaginary part dropped (numpy's ComplexWarning only)
    with pytest.raises(InvalidParameterError, match=r"x0 of simulate must be (real|numeric)"):
        v.as_vector(bad, "x0", owner="simulate", size=None if np.ndim(bad) == 0 else 2)


def test_as_vector_broadcasts_scalars_and_checks_size():
    np.testing.assert_array_equal(v.as_vector(3, "u", size=2), [3.0, 3.0])
    with pytest.raises(DimensionError, match="x0 must have nx=3 entries; got 2"):
        v.as_vector([1, 2], "x0", size=3, label="nx")


def test_as_weight_forms_and_psd():
    np.testing.assert_array_equal(v.as_weight([1, 2], "Q"), np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(v.as_weight(2, "Q", size=2), 2 * np.eye(2))
    with pytest.raises(InvalidParameterError, match=r"positive semidefinite \(min eigenvalue -1"):
        v.as_weight([[1, 0], [0, -1]], "Q")
    with pytest.raises(InvalidParameterError, match="symmetric"):
        v.as_weight([[1, 1], [0, 1]], "Q")
    with pytest.raises(InvalidParameterError, match="positive definite"):
        v.as_weight([[1, 0], [0, 0]], "R", definite=True)
    with pytest.raises(DimensionError, match="must be nu=2x2"):
        v.as_weight(np.eye(3), "R", size=2, label="nu")


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "3", None])
def test_as_int_rejects(bad):
    with pytest.raises(InvalidParameterError, match=r"The 'horizon' parameter of LinearMPC must be an int >= 1\. Got"):
        v.as_int(bad, "horizon", owner="LinearMPC", minimum=1)


def test_as_choice_suggests():
    with pytest.raises(InvalidParameterError, match="Did you mean 'condensed'"):
        v.as_choice("condenced", "formulation", choices=("condensed", "sparse"))


def test_as_bounds_forms():
    lo, hi = v.as_bounds((-1, [2, 3]), "u", size=2)
    np.testing.assert_array_equal(lo, [-1, -1])
    np.testing.assert_array_equal(hi, [2, 3])
    lo, hi = v.as_bounds(2.0, "u", size=2)
    np.testing.assert_array_equal(lo, [-2, -2])
    lo, hi = v.as_bounds((None, np.inf), "u", size=1)
    assert lo[0] == -np.inf and hi[0] == np.inf
    with pytest.raises(InvalidParameterError, match="lo > hi at entry 1"):
        v.as_bounds(([0, 2], [1, 1]), "u", size=2)
    with pytest.raises(InvalidParameterError, match="must not contain NaN"):
        v.as_bounds((np.nan, 1), "u", size=1)
    with pytest.raises(InvalidParameterError, match="must be >= 0"):
        v.as_bounds(-1.0, "u", size=1)
    with pytest.raises(InvalidParameterError, match="pair"):
        v.as_bounds((1, 2, 3), "u", size=1)


def test_checked_keywords_suggests_and_is_recede_error():
    @v.checked_keywords
    def f(a, *, horizon=1):
        return a + horizon

    assert f(1, horizon=2) == 3
    with pytest.raises(UnknownParameterError, match="Did you mean 'horizon'") as info:
        f(1, horizn=3)
    assert isinstance(info.value, RecedeError) and isinstance(info.value, TypeError)


# -- the checks shared by estimation, systems and mpc (moved into _validate) --------------------------------
def test_check_measured_indices_and_errors_name_the_argument():
    from recede._validate import check_measured
    assert check_measured(None, 3, "Owner") == (0, 1, 2)
    assert check_measured(2, 3, "Owner") == (2,) and check_measured([2, 0], 3, "Owner") == (2, 0)
    for bad, text in (([3], "has index 3, but the system has ny=3"), ([1, 1], "lists output 1 twice"),
                      ([], "must name at least one output"), ("0", "must be a sequence of output indices"),
                      ([0.5], "must contain int output indices")):
        with pytest.raises(InvalidParameterError, match=re.escape(text)) as info:
            check_measured(bad, 3, "Owner")
        assert "'measured' parameter of Owner" in str(info.value)


def test_format_mode_shows_the_imaginary_part_only_when_there_is_one():
    from recede._validate import format_mode
    assert format_mode(complex(0.5, 0.0)) == "0.5" and format_mode(complex(1.0, -0.25)) == "1-0.25j"


def test_as_factors_defaults_to_ones_and_refuses_non_positive_factors():
    from recede._validate import as_factors
    np.testing.assert_array_equal(as_factors(None, "x", 2, "nx", "Owner"), [1.0, 1.0])
    np.testing.assert_array_equal(as_factors(3.0, "x", 2, "nx", "Owner"), [3.0, 3.0])
    with pytest.raises(InvalidParameterError, match=re.escape("x of Owner must hold positive scale factors")):
        as_factors([1.0, 0.0], "x", 2, "nx", "Owner")


def test_reject_missing_names_the_missing_arguments():
    import inspect

    from recede._validate import reject_missing
    from recede.errors import MissingParameterError

    def f(a, b, *, c=1):
        return a, b, c

    reject_missing("f", inspect.signature(f), (1, 2), {})  # complete: nothing raised
    with pytest.raises(MissingParameterError, match="f") as info:
        reject_missing("f", inspect.signature(f), (1,), {})
    assert "b" in str(info.value) and isinstance(info.value, RecedeError)

"""Disturbance distributions for stochastic MPC: i.i.d. additive ``w_t`` with a known law.

Gaussian   ``w ~ N(mean, covariance)`` (covariance symmetric positive semidefinite, possibly singular)
Empirical  the empirical law of a sample array: each draw is one row of the array, picked uniformly

Both draw with a ``numpy.random.Generator`` through ``sample(rng, n) -> (n, dim)``, which is also what
``recede.monte_carlo(disturbance=...)`` uses to draw ``w_t`` (i.i.d. over time and runs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._frozen import Frozen, view
from ..._validate import as_int, as_matrix, as_vector, check_psd, describe
from ...errors import DimensionError, InvalidParameterError

FloatArray = NDArray[np.float64]

__all__ = ["Gaussian", "Empirical", "check_distribution"]


def _generator(rng: Any, owner: str) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise InvalidParameterError(
            f"The 'rng' parameter of {owner} must be a numpy.random.Generator (np.random.default_rng(seed)); "
            f"got {describe(rng)}.")
    return rng


def _frozen(arr: FloatArray) -> FloatArray:
    arr.flags.writeable = False
    return arr


class _Law(Frozen):
    """What Gaussian and Empirical share: the dimension, mean and covariance of w, and ``sample``."""

    __slots__ = ("_mean", "_covariance")
    __array_ufunc__ = None
    _mean: FloatArray
    _covariance: FloatArray

    @property
    def dim(self) -> int:
        """Dimension of w."""
        return int(self._mean.size)

    mean: FloatArray = view("_mean", "Mean of w (of the law), shape (dim,).")
    covariance: FloatArray = view(
        "_covariance", "Covariance of w (of the law; an Empirical's divides by M), shape (dim, dim).")

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` independent draws, shape (n, dim) (how: ``_draw``)."""
        owner = f"{type(self).__name__}.sample"
        return self._draw(_generator(rng, owner), as_int(n, "n", owner=owner, minimum=0))

    def _draw(self, gen: np.random.Generator, n: int) -> FloatArray:
        raise NotImplementedError  # pragma: no cover


class Gaussian(_Law):
    """The Gaussian law ``N(mean, covariance)`` of an additive disturbance, i.i.d. over time.

    Parameters
    ----------
    mean : array_like, shape (dim,)
        Mean of w (finite).
    covariance : array_like, shape (dim, dim)
        Covariance of w: symmetric positive semidefinite; a singular covariance means w lies in
        ``mean + range(covariance)`` (a disturbance that acts on some states only).

    Raises
    ------
    DimensionError
        ``mean`` is not a vector or ``covariance`` is not (dim, dim).
    InvalidParameterError
        Non-finite entries, or a covariance that is not symmetric positive semidefinite.
    """

    __slots__ = ("_root",)
    _root: FloatArray
    _immutable = "Gaussian is immutable; build a new one."
    _fields = ("mean", "covariance")

    def __init__(self, mean: Any, covariance: Any) -> None:
        owner = "Gaussian"
        m = as_vector(mean, "mean", owner=owner, broadcast=False).copy()
        if m.size == 0:
            raise DimensionError(f"mean of {owner} must have at least one entry; got {describe(mean)}.")
        n = m.size
        S = as_matrix(covariance, "covariance", owner=owner, shape=(n, n), labels=("dim", "dim")).copy()
        check_psd(S, "covariance", owner=owner)
        S = 0.5 * (S + S.T)
        lam, V = np.linalg.eigh(S)
        root = V * np.sqrt(np.clip(lam, 0.0, None))  # root @ root.T = S
        for name, value in (("_mean", _frozen(m)), ("_covariance", _frozen(S)), ("_root", _frozen(root))):
            object.__setattr__(self, name, value)

    def _draw(self, gen: np.random.Generator, n: int) -> FloatArray:
        """``mean + L xi`` with ``L L' = covariance``, xi standard normal."""
        out: FloatArray = self._mean + gen.standard_normal((n, self.dim)) @ self._root.T
        return out

    def __repr__(self) -> str:
        return f"Gaussian(dim={self.dim}, mean={np.array2string(self._mean, precision=4)}, " \
               f"std={np.array2string(np.sqrt(np.diag(self._covariance)), precision=4)})"


class Empirical(_Law):
    """The empirical law of a sample array: a draw is one of its rows, each with probability 1/M.

    Parameters
    ----------
    samples : array_like, shape (M, dim)
        M >= 2 observed (or simulated) disturbance vectors, finite. A 1-D array is read as M scalar
        samples (dim = 1).

    Raises
    ------
    DimensionError
        ``samples`` is not 1-D or 2-D, or has fewer than two rows.
    InvalidParameterError
        Non-finite entries.

    Notes
    -----
    ``mean`` and ``covariance`` are those of the empirical law (the covariance divides by M).
    """

    __slots__ = ("_samples",)
    _samples: FloatArray
    _immutable = "Empirical is immutable; build a new one."
    _fields = ("samples",)

    def __init__(self, samples: Any) -> None:
        owner = "Empirical"
        arr = np.asarray(samples, dtype=np.float64) if not isinstance(samples, np.ndarray) else samples
        if arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        X = as_matrix(arr, "samples", owner=owner).copy()
        if X.shape[0] < 2 or X.shape[1] < 1:
            raise DimensionError(f"samples of {owner} must have shape (M, dim) with M >= 2 and dim >= 1; "
                                 f"got shape {X.shape}.")
        mean = X.mean(axis=0)
        D = X - mean
        for name, value in (("_samples", _frozen(X)), ("_mean", _frozen(mean)),
                            ("_covariance", _frozen(D.T @ D / X.shape[0]))):
            object.__setattr__(self, name, value)

    samples: FloatArray = view("_samples", "The sample array, shape (M, dim).")

    def _draw(self, gen: np.random.Generator, n: int) -> FloatArray:
        """Rows of ``samples`` picked uniformly with replacement."""
        return self._samples[gen.integers(self._samples.shape[0], size=n)]

    def __repr__(self) -> str:
        return f"Empirical(dim={self.dim}, M={self._samples.shape[0]})"


def check_distribution(w: Any, n: int, owner: str, name: str = "disturbance") -> Gaussian | Empirical:
    """Check that ``w`` is a Gaussian or Empirical of dimension n."""
    if not isinstance(w, (Gaussian, Empirical)):
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner} must be a Gaussian(mean, covariance) or an Empirical(samples) "
            f"(the law of w); got {describe(w)}.")
    if w.dim != n:
        raise DimensionError(f"The '{name}' distribution of {owner} has dimension {w.dim}; the model has nx={n}.")
    return w

"""The shared docstring blocks: expanded in place, indented like their mark, and none left unexpanded."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import recede
from recede._docstrings import SHARED, shared_doc


def test_a_mark_becomes_its_block_indented_like_the_mark():
    def plot(title=None, figure=None, figsize=None):
        """Draw.

        Parameters
        ----------
        .. shared:: figure

        Returns
        -------
        Figure
        """

    shared_doc(plot)
    doc = plot.__doc__
    assert ".. shared::" not in doc
    block = "\n".join("        " + line if line else "" for line in SHARED["figure"].splitlines())
    assert block in doc
    assert doc.index("Parameters") < doc.index("title : str, optional") < doc.index("Returns")


def test_an_unknown_block_fails_at_definition():
    class Widget:
        """A widget.

        .. shared:: no_such_block
        """

    with pytest.raises(KeyError, match="no_such_block"):
        shared_doc(Widget)


def test_a_docstring_without_marks_or_none_is_left_alone():
    def f():
        """Plain."""

    def g():
        pass

    assert shared_doc(f).__doc__ == "Plain."
    assert shared_doc(g).__doc__ is None


def test_no_public_docstring_of_the_package_keeps_a_mark():
    left = []
    for info in pkgutil.walk_packages(recede.__path__, "recede."):
        if info.name == "recede._docstrings":  # it describes the mark
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if getattr(obj, "__module__", None) != module.__name__:
                continue
            members = [obj] + ([m for _, m in inspect.getmembers(obj) if callable(m) or isinstance(m, property)]
                               if inspect.isclass(obj) else [])
            for member in members:
                doc = getattr(member, "__doc__", None) or ""
                if ".. shared::" in doc:
                    left.append(f"{module.__name__}.{name}")
    assert not left, f"docstrings with an unexpanded '.. shared::' mark (add @shared_doc): {sorted(set(left))}"

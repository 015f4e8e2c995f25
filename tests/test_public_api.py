"""Every public name resolves: ``contactlearn.__all__`` and the lazy map behind it (a module
renamed without its map entry is caught here, not by a user)."""

import importlib

import pytest

import contactlearn


@pytest.mark.parametrize("name", contactlearn.__all__)
def test_every_public_name_resolves(name):
    assert getattr(contactlearn, name) is not None


@pytest.mark.parametrize(("name", "module"), sorted(contactlearn._LAZY.items()))
def test_each_lazy_name_is_defined_in_the_module_it_points_to(name, module):
    assert getattr(importlib.import_module(f"contactlearn.{module}"), name) is getattr(contactlearn, name)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="module 'contactlearn' has no attribute 'nothing'"):
        contactlearn.nothing  # noqa: B018

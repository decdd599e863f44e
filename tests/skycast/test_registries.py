"""One generic test over every method registry (the pySTEPS interface pattern).

Importing every module of skycast (the pure-science package) and the reader registry of
skycast.storage fills :func:`skycast.registry.all_registries`; every registry must
hold at least one method, return what it registered, and refuse an unknown name with an error
that lists all valid names.
"""

import importlib
import pkgutil

import pytest

import skycast
from skycast.errors import ConfigError
from skycast.registry import Registry, UnknownMethodError, all_registries


def _import_all() -> dict:
    # every module of the science package, and the readers of skycast.storage (which never
    # import prefect)
    import skycast.storage as storage_pkg

    for pkg, prefix in ((skycast, "skycast."), (storage_pkg, "skycast.storage.")):
        for mod in pkgutil.walk_packages(pkg.__path__, prefix):
            if prefix == "skycast." or mod.name.rsplit(".", 1)[-1] == "interface" or mod.ispkg:
                importlib.import_module(mod.name)
    return {k: v for k, v in all_registries().items() if not k.startswith("test-")}


REGISTRIES = _import_all()


def test_known_registries_found():
    assert {"sensor-format", "tonemap", "front-comparison"} <= set(REGISTRIES)


@pytest.mark.parametrize("name", sorted(REGISTRIES))
def test_every_registry(name):
    reg = REGISTRIES[name]
    assert len(reg) >= 1, f"registry {name} is empty"
    for method in reg.names():
        assert reg.get(method) is reg.get_method(method)
        assert method in reg
    with pytest.raises(UnknownMethodError) as err:
        reg.get("no-such-method")
    for method in reg.names():
        assert method in str(err.value)
    assert isinstance(err.value, ConfigError)


def test_registry_helper():
    reg = Registry("test-helper", "test method")

    @reg.register("alpha")
    def alpha():
        """First method."""

    assert reg.get("Alpha ") is alpha
    assert reg.describe() == {"alpha": "First method."}
    with pytest.raises(ValueError, match="already registered"):
        reg.add("alpha", lambda: None)
    with pytest.raises(ValueError, match="lower-case"):
        reg.register("Beta")
    with pytest.raises(UnknownMethodError, match="unknown test method 'gamma'; valid names: alpha"):
        reg.get("gamma")
    with pytest.raises(ValueError, match="already exists"):
        Registry("test-helper", "x")

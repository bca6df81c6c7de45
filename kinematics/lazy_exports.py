"""Package attributes that import their module on first use, so importing a package stays light."""

from importlib import import_module


def lazy_getattr(package: str, exports: dict[str, str]):
    """A module ``__getattr__`` for ``package``: ``exports`` maps a public name to the
    submodule that defines it, imported when the name is first read."""

    def __getattr__(name):
        if name in exports:
            return getattr(import_module(f".{exports[name]}", package), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__

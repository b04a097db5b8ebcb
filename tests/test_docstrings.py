"""Every public class and function of the package has a docstring (what ``pydoc`` shows).

Walks every module under ``cimpc_drake`` (new modules are checked as they appear), skipping private ones
(a ``_`` in the dotted path), and checks each public class and function defined there: the names in the
module's ``__all__``, or without one its non-underscore classes and functions.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import cimpc_drake


# sub-packages that live outside the package folder (pyproject.toml's package-dir), walked on their own
MAPPED = ("cimpc_drake.diagrams",)
# data-only packages (model files, no code); installed, ``cimpc_drake.models`` is found by the walk
DATA = ("cimpc_drake.models",)


def public_modules() -> list[str]:
    """Dotted names of the package's public modules."""
    names = ["cimpc_drake"] + [m.name for m in pkgutil.walk_packages(cimpc_drake.__path__, "cimpc_drake.")]
    for pkg in MAPPED:
        names += [pkg] + [m.name for m in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + ".")]
    names = sorted(set(names))
    return [n for n in names if not any(p.startswith("_") for p in n.split(".")[1:])
            and not any(n == d or n.startswith(d + ".") for d in DATA)]


def undocumented(module) -> list[str]:
    """Public classes and functions defined in ``module`` without a docstring."""
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n in vars(module) if not n.startswith("_")]
    out = []
    for n in names:
        obj = getattr(module, n, None)
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if getattr(obj, "__module__", None) != module.__name__:
            continue  # re-exported: checked where it is defined
        doc = (obj.__doc__ or "").strip()
        if not doc or (inspect.isclass(obj) and doc.startswith(f"{n}(")):  # (a dataclass's generated signature)
            out.append(f"{module.__name__}.{n}")
    return out


def test_public_modules_import_and_are_documented():
    mods = public_modules()
    assert "cimpc_drake.systems.cimpc_controller" in mods and "cimpc_drake.diagrams" in mods
    missing, failed = [], []
    for name in mods:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and not exc.name.startswith("cimpc_drake"):
                continue  # an optional third-party dependency of that module is not installed here
            failed.append(f"{name}: {exc}")
            continue
        except ImportError as exc:
            failed.append(f"{name}: {exc}")
            continue
        if not (mod.__doc__ or "").strip():
            missing.append(f"{name} (module)")
        missing += undocumented(mod)
    assert not failed, failed
    assert not missing, "no docstring: " + ", ".join(missing)


def test_the_check_finds_a_missing_docstring():
    import types

    mod = types.ModuleType("fake_module")
    exec("def documented():\n    'yes'\n\ndef bare():\n    pass\n\nclass Bare:\n    pass\n", mod.__dict__)
    for obj in (mod.documented, mod.bare, mod.Bare):
        obj.__module__ = "fake_module"
    assert undocumented(mod) == ["fake_module.bare", "fake_module.Bare"]


def undocumented_members(module) -> list[str]:
    """Public methods and properties (``fget``) of the public classes defined in ``module`` without a docstring.

    The members defined in the class itself (``vars``, not inherited ones), staticmethods and
    classmethods through their function; ``_`` names (dunders included) are private.
    """
    out = []
    for n, cls in vars(module).items():
        if n.startswith("_") or not inspect.isclass(cls) or getattr(cls, "__module__", None) != module.__name__:
            continue
        for mn, member in vars(cls).items():
            if mn.startswith("_"):
                continue
            f = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
            if inspect.isfunction(f) and not (f.__doc__ or "").strip():
                out.append(f"{module.__name__}.{n}.{mn}")
    return out


def test_public_methods_and_properties_are_documented():
    try:
        names = public_modules()
    except ModuleNotFoundError as exc:
        if exc.name not in MAPPED:
            raise
        # the source tree on sys.path, not installed: the mapped sub-packages are not importable
        # (test_public_modules_import_and_are_documented fails on it); check the rest
        names = [n for n in ["cimpc_drake"] + [m.name for m in pkgutil.walk_packages(cimpc_drake.__path__,
                                                                                    "cimpc_drake.")]
                 if not any(p.startswith("_") for p in n.split(".")[1:])
                 and not any(n == d or n.startswith(d + ".") for d in DATA)]
    assert "cimpc_drake.systems.cimpc_controller" in names
    missing = []
    for name in names:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue  # reported by test_public_modules_import_and_are_documented
        missing += undocumented_members(mod)
    assert not missing, f"{len(missing)} without a docstring: " + ", ".join(missing)


def test_the_member_check_finds_a_missing_docstring():
    import types

    mod = types.ModuleType("fake_module")
    exec("class C:\n    'doc'\n    def ok(self):\n        'yes'\n    def bare(self):\n        pass\n"
         "    def _private(self):\n        pass\n    @property\n    def prop(self):\n        return 1\n"
         "    @staticmethod\n    def st():\n        pass\n    @classmethod\n    def cm(cls):\n        'yes'\n"
         "\nclass _Hidden:\n    def bare(self):\n        pass\n", mod.__dict__)
    for obj in (mod.C, mod._Hidden):
        obj.__module__ = "fake_module"
    assert undocumented_members(mod) == ["fake_module.C.bare", "fake_module.C.prop", "fake_module.C.st"]

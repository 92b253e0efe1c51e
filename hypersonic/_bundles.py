"""Imports across FMU bundles that share one process (pure Python).

Each FMU bundles only the modules of this package its script imports
(hypersonic.fmu.build). FMUs loaded into one process share sys.modules, so
the `hypersonic` package is the copy of the first FMU loaded, and another
FMU's script may import a module that copy lacks (the guidance's modules
when the plant loaded first). BundleFinder, last on sys.meta_path, finds
such a module in the bundles on sys.path (folders holding a `hypersonic`
package with the MARKER file the builder writes), in sys.path order: the
FMU instantiated last (pythonfmu puts its resources first) comes first.
It is installed only when the package itself was loaded from a bundle.
"""
from __future__ import annotations

import importlib.util
import sys
from importlib.abc import MetaPathFinder
from pathlib import Path

MARKER = "BUNDLED"
PACKAGE = __name__.rpartition(".")[0]


class BundleFinder(MetaPathFinder):
    """A module of the package missing from the loaded copy, in another bundle."""

    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith(PACKAGE + "."):
            return None
        parts = fullname.split(".")[1:]
        for entry in sys.path:
            if not isinstance(entry, str):
                continue
            root = Path(entry or ".") / PACKAGE
            if not (root / MARKER).is_file():
                continue
            base = root.joinpath(*parts)
            if (base / "__init__.py").is_file():
                return importlib.util.spec_from_file_location(
                    fullname, base / "__init__.py", submodule_search_locations=[str(base)])
            if base.with_suffix(".py").is_file():
                return importlib.util.spec_from_file_location(fullname, base.with_suffix(".py"))
        return None


def install() -> None:
    """Append one BundleFinder to sys.meta_path (after the normal finders)."""
    if not any(type(f).__name__ == "BundleFinder" for f in sys.meta_path):
        sys.meta_path.append(BundleFinder())

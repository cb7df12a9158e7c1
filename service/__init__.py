"""safehrc: collision-handling safety layer for collaborative arms (1 kHz, CANopen CiA 402).

Importing the package pins numba's kernel cache to this version of the code: when
``NUMBA_CACHE_DIR`` is set (the service sets it, systemd/safehrc.service), the kernels are
cached in a subdirectory named by a fingerprint of the package's sources. numba checks a
cached kernel only against its own source file, so a kernel that inlines one from another
module would otherwise survive an upgrade that changed only the other module.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

__version__ = "0.1.0"

_VERSIONED = "SAFEHRC_NUMBA_CACHE_BASE"
"""Set once the cache directory has been pinned (child processes inherit both variables)."""


_SOURCE_PACKAGES = ("safehrc", "safehrc.drivers", "safehrc.sim_plant")
"""The package's source roots: ``safehrc`` and the packages pyproject maps from outside
``service/``; an installed wheel nests them, an editable install does not."""


def source_fingerprint() -> str:
    """sha256 over the package's Python sources, keyed by module path: the same for an
    editable install and a wheel of the same code (the numba cache's directory, a cluster
    worker's identity)."""
    import importlib.util

    digest = hashlib.sha256()
    roots = {"safehrc": Path(__file__).resolve().parent}
    for name in _SOURCE_PACKAGES[1:]:
        spec = importlib.util.find_spec(name)
        locations = spec.submodule_search_locations if spec else None
        if locations:
            roots[name] = Path(next(iter(locations))).resolve()
    nested = set(roots.values())
    for name, root in sorted(roots.items()):
        for path in sorted(root.rglob("*.py")):
            if any(p in nested and p != root for p in path.parents):
                continue  # a mapped package inside this root: hashed under its own name
            digest.update(f"{name}/{path.relative_to(root).as_posix()}".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _pin_numba_cache() -> None:
    base = os.environ.get(_VERSIONED) or os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        return
    pinned = str(Path(base) / f"safehrc-{__version__}-{source_fingerprint()[:16]}")
    os.environ[_VERSIONED] = base
    os.environ["NUMBA_CACHE_DIR"] = pinned
    if "numba" in sys.modules:  # imported before us: its configuration was read already
        sys.modules["numba"].config.CACHE_DIR = pinned


_pin_numba_cache()

"""visservo: visual-servo tracking control of a unicycle seen by a fixed ceiling camera."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

# Modules whose numba kernels are compiled together (loop.py inlines kernels.py's).
COMPILED_SOURCES = ("kernels.py", "loop.py", "batch.py")


def numba_cache_dir(package: Path = Path(__file__).parent) -> Path:
    """numba's on-disk cache, in a folder named by the content of the compiled sources.

    numba revalidates a cached function against its own file only: the compiled loop
    inlines kernels from kernels.py, so after an edit there it would silently reuse the
    old machine code (e.g. a new law running as the paper's). A content-named folder
    makes any edit start a fresh cache.
    """
    digest = hashlib.sha256()
    for name in COMPILED_SOURCES:
        digest.update((package / name).read_bytes())
    return package / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"


def _use_content_named_cache() -> None:
    if "NUMBA_CACHE_DIR" in os.environ:
        return  # the user chose one
    try:
        path = str(numba_cache_dir())
    except OSError:
        return
    if "numba" in sys.modules:  # already configured: numba reads this when it decorates
        sys.modules["numba"].config.CACHE_DIR = path
    else:
        os.environ["NUMBA_CACHE_DIR"] = path


_use_content_named_cache()

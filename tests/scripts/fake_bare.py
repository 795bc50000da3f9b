"""A stand-in for the bare CUDA machine's Python: only the packages its image holds.

`make_bare_site` symlinks, from this venv's site-packages, the distributions the image lists
(scripts/gpu_bundle.py's BARE_IMAGE_PACKAGES) and what they themselves require, and nothing the
bundle provides; `bare_python` is this venv's interpreter run with -S on that folder alone. A
package the bundle forgot then fails to import here as it would there.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import sys
from pathlib import Path
from types import ModuleType


def make_bare_site(gpu_bundle: ModuleType, dest: Path, site: Path) -> set[str]:
    site = site.resolve()
    found = md.distributions(path=[str(site)])
    dists = {gpu_bundle.canonical(d.metadata["Name"]): d for d in found}
    requirement = gpu_bundle._requirement_cls()
    env = gpu_bundle.target_environment(f"{sys.version_info[0]}.{sys.version_info[1]}")
    chosen: set[str] = set()
    todo = [n for n in gpu_bundle.BARE_IMAGE_PACKAGES if n in dists]
    while todo:
        name = todo.pop()
        if name in chosen or name in gpu_bundle.BUNDLED:
            continue
        chosen.add(name)
        for text in dists[name].requires or []:
            req = requirement(text)
            if req.marker is not None and not req.marker.evaluate(env):
                continue
            if gpu_bundle.canonical(req.name) in dists:
                todo.append(gpu_bundle.canonical(req.name))
    dest.mkdir(parents=True, exist_ok=True)
    for name in chosen:
        for f in dists[name].files or []:
            top = f.parts[0]
            if top in ("..", "__pycache__") or top.endswith(".pth"):
                continue
            if (site / top).exists() and not (dest / top).exists():
                os.symlink(site / top, dest / top)
    return chosen


def bare_python(folder: Path, bare_site: Path) -> str:
    """A wrapper: this venv's interpreter without its site-packages, seeing `bare_site` only
    (after whatever PYTHONPATH the caller sets)."""
    wrapper = folder / "bare-python"
    wrapper.write_text(
        "#!/bin/sh\n"
        f'PYTHONPATH="${{PYTHONPATH:+$PYTHONPATH:}}{bare_site}" exec "{sys.executable}" -S "$@"\n'
    )
    wrapper.chmod(0o755)
    return str(wrapper)

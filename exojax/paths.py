"""Where the package finds the files it ships: the processed datasets and the MJCF assets.

The repository layout (SPEC) keeps `datasets/` and `assets/` at the top level, beside the
package, so the package is installed editable (`pip install -e .`). `EXOJAX_DATASETS` and
`EXOJAX_ASSETS` point elsewhere when needed.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def datasets_dir() -> Path:
    """The folder holding the shipped pattern sets (`gait.SET_NAMES`)."""
    return _existing(Path(os.environ.get("EXOJAX_DATASETS", REPO_ROOT / "datasets")), "EXOJAX_DATASETS")


def assets_dir() -> Path:
    """The folder holding the MJCF model files."""
    return _existing(Path(os.environ.get("EXOJAX_ASSETS", REPO_ROOT / "assets")), "EXOJAX_ASSETS")


def _existing(path: Path, var: str) -> Path:
    if not path.is_dir():
        raise FileNotFoundError(
            f"{path} does not exist: install exojax from a clone with `pip install -e .`, "
            f"or set {var} to the folder"
        )
    return path

"""The extension module (Rust, over the unspool library); use the package's functions instead."""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

__version__: str

def run(
    scenario: Union[str, PathLike[str]],
    set: Optional[Dict[str, Any]],
    out: Optional[Union[str, PathLike[str]]],
    jobs: Optional[int],
    force: bool,
    retry_failed: bool,
    verify: bool,
    replace_grid: bool,
    progress: Optional[Callable[[int, int, float], None]],
) -> str:
    """The grid run; the `unspool run --format json` document."""

def check(scenario: Union[str, PathLike[str]], set: Optional[Dict[str, Any]]) -> str:
    """The `unspool check --format json` document."""

def runs(dir: Union[str, PathLike[str]]) -> List[Tuple[str, str, bool]]:
    """Each run of the directory's grid: (run id, status or "missing"/"damaged", done)."""

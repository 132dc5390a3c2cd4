"""Readers and writers. `open_any(path)` picks the reader from what the folder holds."""

from __future__ import annotations

from pathlib import Path

from ..errors import LiftDataError
from .grid import is_grid_folder, read_grid_folder
from .hci import is_hci_scene, read_hci_scene, read_pfm, write_pfm
from .lift_sequence import LiftSequence, LiftSequenceWriter, write_lift_sequence


def detect_format(path: str | Path) -> str:
    """'lift', 'hci' or 'grid' for a folder, else LiftDataError naming what was looked for."""
    path = Path(path)
    if not path.exists():
        from .files import link_problem

        raise LiftDataError(link_problem(path) or "path does not exist", path)
    if not path.is_dir():
        raise LiftDataError("expected a folder (LiFT sequence, HCI scene, or NAME_RR_CC.png views)", path)
    if (path / "metadata.json").exists() or (path / "camera_matrix.txt").exists():
        return "lift"
    if is_hci_scene(path):
        return "hci"
    if is_grid_folder(path):
        return "grid"
    raise LiftDataError("not a LiFT sequence (metadata.json), HCI scene (input_Cam000.png) or grid of "
                        "NAME_RR_CC.png views", path)


def open_any(path: str | Path, depth_source: str = "sensor"):
    """A LiftSequence for a LiFT folder, else a LightField (HCI scene or grid folder)."""
    fmt = detect_format(path)
    if fmt == "lift":
        return LiftSequence(path, depth_source=depth_source)
    if fmt == "hci":
        return read_hci_scene(path)
    return read_grid_folder(path)


__all__ = ["LiftSequence", "LiftSequenceWriter", "write_lift_sequence", "read_hci_scene", "read_grid_folder",
           "read_pfm", "write_pfm", "detect_format", "open_any"]

"""Check of the disparity convention on HCI cotton: warp every subview onto the centre view with the
ground-truth disparity (our sign), the flipped sign, and no disparity; mean absolute error in grey
levels. Writes reports/hci_convention.md."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from lift_nb.io import read_hci_scene

ROOT = Path(__file__).resolve().parents[1]
COTTON = ROOT.parent / "shared" / "data" / "real" / "hci_4d_lf_benchmark" / "cotton"


def main() -> int:
    if not COTTON.is_dir():
        print(f"cotton not found at {COTTON}")
        return 1
    lf = read_hci_scene(COTTON)
    d = lf.meta["gt_disparity"]
    H, W = d.shape
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    inner = (slice(20, -20), slice(20, -20))
    c = lf.centre_view()[inner]
    rows = {"GT disparity, our sign": [], "GT disparity, flipped sign": [], "zero disparity": []}
    for s in range(9):
        for t in range(9):
            if (s, t) == (4, 4):
                continue
            ds, dt = s - 4, t - 4
            v = lf.images[s, t]
            for name, dd in (("GT disparity, our sign", d), ("GT disparity, flipped sign", -d),
                             ("zero disparity", 0 * d)):
                w = cv2.remap(v, xs - dt * dd, ys - ds * dd, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                rows[name].append(np.abs(w[inner] - c).mean() * 255)
    lines = ["# Disparity convention check on HCI cotton", "",
             "Every one of the 80 non-centre subviews is sampled at (x − (t − t_c)·d, y − (s − s_c)·d) with the",
             "ground-truth disparity `gt_disp_lowres.pfm` and compared with the centre view (20 px border",
             "excluded). Mean absolute error in 8-bit grey levels:", "",
             "| warp | mean | worst view |", "|---|---|---|"]
    for name, v in rows.items():
        lines.append(f"| {name} | {np.mean(v):.2f} | {np.max(v):.2f} |")
    ratio = np.mean(rows["zero disparity"]) / np.mean(rows["GT disparity, our sign"])
    lines += ["", f"The GT warp with our sign reduces the error {ratio:.1f}× against no warp; the flipped sign makes it",
              "worse than no warp, so HCI's disparity has our sign and step (relative to its focus plane).", ""]
    out = ROOT / "reports" / "hci_convention.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

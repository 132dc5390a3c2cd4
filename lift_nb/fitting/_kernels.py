"""Compiled (numba) kernel of the SH initialisation's visibility test: the point z-buffers.

Imported lazily by :func:`lift_nb.fitting.sh_init.point_zbuffers` (compiled on first use, then loaded
from numba's on-disk cache). It computes exactly what the numpy formulation there computes (kept as
:func:`lift_nb.fitting.sh_init.point_zbuffers_numpy`; tests/fitting compare the two bit for bit): the
same disc test in the same float64 arithmetic, and a per-pixel minimum, whose result does not depend
on the order the points are visited in. The numpy version builds (2R + 1)² masked copies of every
view's points; the loop touches each covered pixel once, without temporaries.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def zbuffer_discs(pix, z, rho, R, width, height, out):  # pragma: no cover - compiled
    """out[v, y·W + x] = min z over the points whose disc covers pixel (x, y) of view v.

    pix (V, N, 2) float64, z (V, N), rho (V, N) disc radii in px, R the offset bound, out (V, H·W)
    float64 filled with +inf. A point counts in front of the view (z > 1e-9); its disc is the pixels
    within rho of its projection among the (2R + 1)² around the nearest one, which always counts.
    """
    V, N = z.shape
    for v in range(V):
        for n in range(N):
            zn = z[v, n]
            if not zn > 1e-9:
                continue
            x, y = pix[v, n, 0], pix[v, n, 1]
            cx, cy = np.rint(x), np.rint(y)
            r2 = rho[v, n] ** 2
            for dy in range(-R, R + 1):
                qy = cy + dy
                if qy < 0 or qy > height - 1:
                    continue
                for dx in range(-R, R + 1):
                    qx = cx + dx
                    if qx < 0 or qx > width - 1:
                        continue
                    d2 = (qx - x) ** 2 + (qy - y) ** 2
                    if d2 <= r2 or (dx == 0 and dy == 0):
                        k = int(qy) * width + int(qx)
                        if zn < out[v, k]:
                            out[v, k] = zn

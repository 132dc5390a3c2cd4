"""lift_nb.allocator: freed light-field-sized arrays are reused without new page faults, and
LIFT_MALLOC=default leaves glibc as it is."""

import json
import os
import subprocess
import sys

import pytest

PROBE = r"""
import json, resource, numpy as np
from lift_nb.allocator import keep_freed_memory
tuned = keep_freed_memory()
def faults(): return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
a = np.ones((81, 240, 320, 3), np.float32)   # a 320x240 light field, 75 MB
b = a - 0.5; del b                            # the first temporary of its size
f0 = faults(); b = a - 0.5; f1 = faults()     # the next one: fresh pages, or the freed block again
print(json.dumps({"tuned": tuned, "faults": f1 - f0, "ok": bool((b == 0.5).all())}))
"""


def _probe(**env) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True,
                         env={**os.environ, **env})
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt is Linux-only")
def test_a_freed_light_field_is_reused_without_page_faults():
    default, tuned = _probe(LIFT_MALLOC="default"), _probe(LIFT_MALLOC="")
    assert default["tuned"] is False and tuned["tuned"] is True
    assert default["ok"] and tuned["ok"]
    # glibc maps a block this large afresh every time (at least one fault per huge page); tuned, the
    # freed block comes back from the heap
    assert default["faults"] > 0 and tuned["faults"] * 10 < default["faults"], (default, tuned)

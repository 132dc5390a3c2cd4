# lift_nb — two commands on a fresh machine: `make demo` and `make test`.
# Both create .venv when missing, install system libraries (as root, when missing), torch==2.13.0
# first (the CPU wheel; anything else could pull a multi-GB CUDA build), then the pinned rest.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip -q --disable-pip-version-check
STAMP  := $(VENV)/.installed
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
export VTK_DEFAULT_OPENGL_WINDOW := vtkEGLRenderWindow
export PYTHONWARNINGS := ignore::DeprecationWarning

.PHONY: demo test lab browser screenshots data bench bench-quick reports reports-smoke notebooks benchmarks clean-venv syslibs

$(STAMP): requirements.txt pyproject.toml
	@$(MAKE) --no-print-directory syslibs
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "installing torch==2.13.0 (CPU) ..."
	@$(PIP) install torch==2.13.0 2>&1 | grep -v "^WARNING: Location" || true
	@$(PY) -W ignore -c "import torch" || { echo "torch install failed"; exit 1; }
	@echo "installing pinned requirements ..."
	@$(PIP) install -r requirements.txt 2>&1 | grep -v "^WARNING: Location" || true
	@$(PIP) install --no-deps -e . 2>&1 | grep -v "^WARNING: Location" || true
	@$(PY) -c "import numpy, scipy, cv2, open3d, kornia, numba, papermill, lift_nb" || { echo "install incomplete"; exit 1; }
	@touch $(STAMP)

# open3d needs libusb-1.0 at import time; it is not on a fresh Debian image.
syslibs:
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null; then \
	    echo "installing libusb-1.0-0 ..."; \
	    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null || { echo "apt-get install libusb-1.0-0 failed"; exit 1; }; \
	  else echo "warning: libusb-1.0-0 is missing and cannot be installed (not root): open3d will not import"; fi; \
	fi

demo: $(STAMP)
	$(PY) -m lift_nb.demo

# Debian's chromium for the real-browser test (tests/browser/), when root and missing (~100 MB, ~30 s);
# without it (not root, no network) that one test skips and says why.
browser:
	@if ! command -v chromium >/dev/null && [ ! -x /usr/lib/chromium/chromium ]; then \
	  if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null; then \
	    echo "installing chromium (for tests/browser) ..."; \
	    (apt-get install -y -qq --no-install-recommends chromium || (apt-get update -qq && \
	      apt-get install -y -qq --no-install-recommends chromium)) >/dev/null 2>&1 || \
	      echo "warning: apt-get install chromium failed: the browser test will skip"; \
	  else echo "note: chromium is missing and cannot be installed (not root): the browser test will skip"; fi; \
	fi

test: $(STAMP) browser
	$(PY) tools/build_notebooks.py --check
	LIFT_NO_BROWSER_INSTALL=1 $(PY) -m pytest -q

# The real-browser test with its screenshots kept beside the notebooks' reports (reports/00_*/,
# reports/04_*/); `make test` keeps them in runs/browser/ so that a test run leaves git clean.
screenshots: $(STAMP) browser
	LIFT_BROWSER_SHOTS=reports LIFT_NO_BROWSER_INSTALL=1 $(PY) -m pytest -q tests/browser

# A free loopback port, --allow-root only as root, the URL printed; figures inline (no MPLBACKEND here:
# lift_nb.notebook.setup picks inline under JupyterLab, Agg headless).
lab: $(STAMP)
	$(PY) -m lift_nb.lab

# The notebooks are their percent sources notebooks/NN_name.py; this writes executable .ipynb copies
# (no outputs, never committed) into build/notebooks/ for tools that want .ipynb.
notebooks: $(STAMP)
	$(PY) tools/build_notebooks.py --ipynb build/notebooks

data: $(STAMP)
	$(PY) -m lift_nb.synthetic.suite --out data/synthetic

# The lift bench runs that notebooks 07 and 08 read (reports/bench/runs/, not committed; needs
# `make data`; resumable: rerun after an interruption). Commands as in reports/bench/README.md.
# Every row over NOISE_SEEDS noisy copies of each sequence (mean ± std, targets judged beyond the
# spread); `make bench-quick` (NOISE_SEEDS=0): each sequence once, as stored, for development.
NOISE_SEEDS ?= 3
bench: $(STAMP)
	NOISE_SEEDS=$(NOISE_SEEDS) LIFT=$(VENV)/bin/lift PY=$(PY) benchmarks/bench_lift_suite.sh data/synthetic reports/bench
	$(PY) benchmarks/lift_targets.py --bench reports/bench --drift reports/bench/drift

bench-quick:
	$(MAKE) bench NOISE_SEEDS=0

# Full run regenerates the committed reports/ from data/ and the bench runs (on a clean clone it stops
# in one line naming `make data` / `make bench`); SMOKE=1 (or reports-smoke) runs tiny data into reports/_smoke/.
reports: $(STAMP)
	$(VENV)/bin/lift reports $(if $(SMOKE),--smoke,)

reports-smoke: $(STAMP)
	$(VENV)/bin/lift reports --smoke

benchmarks: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)

# ShelfOcc: `make demo` runs the label engine on the embedded synthetic sequence; `make test` runs the tests.
# Both set up what they need on a fresh machine (idempotent: re-running skips what is installed).
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
# Prebuilt wheels (e.g. mmcv 2.1.0 built with CPU ops) are taken from here when the folder exists.
WHEELS ?= $(wildcard ../shared/wheels)
FIND_LINKS := $(if $(WHEELS),--find-links $(WHEELS),)
# The torch build to install when none is importable (CPU here; bring your CUDA build on GPUs).
TORCH_SPEC ?= torch==2.13.0
DEMO_DIR ?= work_dirs/demo
# The linter pinned in requirements/tests.txt (setup-full installs it; `make lint` alone installs just it).
RUFF_SPEC ?= $(shell grep -oE '^ruff[^ #]*' requirements/tests.txt)

# Every pip call honours these constraints (numpy < 2 and an OpenCV build that allows it).
CONSTRAINTS := -c requirements/constraints.txt
# Set-up steps leave a stamp per interpreter (keyed on sys.prefix, so another venv gets its own):
# a second `make test` skips the pip resolutions unless setup.py, requirements/ or the mmcv script
# changed. `make clean-setup` (or rm -rf .make) forces them.
STAMPS := .make/$(shell $(PYTHON) -c "import hashlib, sys; print(hashlib.sha1(sys.prefix.encode()).hexdigest()[:12])" 2>/dev/null || echo none)
# A stamp only stands while what it installed is still importable: an environment rebuilt under the
# same prefix (a fresh machine with this checkout's .make/ left over) drops its stale stamps.
FIND_SPECS = $(PYTHON) -c "import importlib.util as u, sys; sys.exit(not all(u.find_spec(m) for m in sys.argv[1:]))"
ifneq ($(shell $(FIND_SPECS) shelfocc 2>/dev/null && echo ok),ok)
$(shell rm -f $(STAMPS)/light $(STAMPS)/full)
endif
ifneq ($(shell $(FIND_SPECS) shelfocc torch mmengine mmcv mmdet mmdet3d pytest 2>/dev/null && echo ok),ok)
$(shell rm -f $(STAMPS)/full)
endif
LIGHT_INPUTS := setup.py requirements/runtime.txt requirements/constraints.txt
FULL_INPUTS := $(LIGHT_INPUTS) requirements/mminstall.txt requirements/mm-deps.txt requirements/mm-nodeps.txt \
	requirements/tests.txt requirements/labelgen.txt tools/install_mmcv.sh

.PHONY: demo test train-demo train-bench bench readme setup-light setup-full check-python lint clean clean-setup

# torch 2.13.0 and the mm stack have no wheels for Python 3.9; setup.py says the same (python_requires).
check-python:
	@$(PYTHON) -c "import sys; sys.exit(sys.version_info < (3, 10))" 2>/dev/null || { \
	  echo "error: ShelfOcc needs Python 3.10 or newer; $(PYTHON) is $$($(PYTHON) --version 2>&1)." \
	       "Make a venv with a newer Python (python3.11 -m venv .venv) and run make PYTHON=.venv/bin/python" >&2; \
	  exit 1; }

$(STAMPS)/light: $(LIGHT_INPUTS) | check-python
	$(PIP) install -q $(CONSTRAINTS) -e .
	@mkdir -p $(@D) && touch $@

setup-light: $(STAMPS)/light

# Order: torch; the stack's dependencies (requirements/mm-deps.txt); the stack itself without its
# dependencies (mm-nodeps.txt, mmcv via tools/install_mmcv.sh), because mmengine and lyft-dataset-sdk
# declare the GUI opencv-python beside our headless build; then the extras. One OpenCV
# (opencv-python-headless) and numpy < 2 throughout, so no step ever reports a conflict.
$(STAMPS)/full: $(FULL_INPUTS) $(STAMPS)/light
	@$(PYTHON) -c "import torch" 2>/dev/null || $(PIP) install -q $(CONSTRAINTS) "$(TORCH_SPEC)"
	$(PIP) install -q $(CONSTRAINTS) -r requirements/mm-deps.txt
	$(PIP) install -q $(CONSTRAINTS) --no-deps -r requirements/mm-nodeps.txt
	@$(PYTHON) -c "import mmcv.ops" 2>/dev/null || MMCV_NO_DEPS=1 PYTHON=$(PYTHON) bash tools/install_mmcv.sh "$(WHEELS)"
	$(PIP) install -q $(CONSTRAINTS) $(FIND_LINKS) -e ".[tests,labelgen]"
	@$(PYTHON) -c "import importlib.metadata as m; import sys; \
	names = {d.metadata['Name'].lower() for d in m.distributions()}; \
	both = {'opencv-python', 'opencv-python-headless'} <= names; \
	both and print('note: opencv-python (installed earlier, outside make) sits beside opencv-python-headless;' \
	               ' both provide cv2. To keep one: pip uninstall -y opencv-python opencv-python-headless' \
	               ' && pip install -c requirements/constraints.txt opencv-python-headless', file=sys.stderr)"
	@mkdir -p $(@D) && touch $@

setup-full: $(STAMPS)/full

demo: setup-light
	$(PYTHON) tools/demo.py --out-dir $(DEMO_DIR)

# The rules of ruff.toml over the whole tree; `make test` lints first, so a violation fails it.
lint:
	@$(PYTHON) -m ruff --version >/dev/null 2>&1 || $(PIP) install -q $(FIND_LINKS) "$(RUFF_SPEC)"
	$(PYTHON) -m ruff check .

test: setup-full lint
	$(PYTHON) -m pytest tests -q -p no:cacheprovider

train-demo: setup-full
	$(PYTHON) tools/train_demo.py

# 8 + 2 synthetic scenes, their labels, the tiny network trained on the labels and on the GT, scored on
# the 2 held-out scenes (work_dirs/train_bench/results.json, results/train_bench.json); resumable.
train-bench: setup-full
	$(PYTHON) tools/train_bench.py

# Each benchmark writes results/<name>.json and re-renders the README tables from it.
bench: setup-light
	$(PYTHON) benchmarks/bench_raycast.py
	$(PYTHON) benchmarks/bench_engine.py
	$(PYTHON) benchmarks/bench_rayiou.py
	$(PYTHON) benchmarks/bench_disk.py

# The README tables, re-rendered from the committed results/*.json.
readme:
	$(PYTHON) tools/update_readmes.py

clean:
	rm -rf work_dirs build *.egg-info

clean-setup:
	rm -rf .make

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

.PHONY: demo test train-demo bench readme setup-light setup-full lint clean

setup-light:
	$(PIP) install -q "numpy>=1.23,<2" -e .

setup-full: setup-light
	@$(PYTHON) -c "import torch" 2>/dev/null || $(PIP) install -q "$(TORCH_SPEC)" "numpy<2"
	@$(PYTHON) -c "import mmcv.ops" 2>/dev/null || bash tools/install_mmcv.sh "$(WHEELS)"
	$(PIP) install -q $(FIND_LINKS) "numpy<2" -e ".[mm,tests,labelgen]"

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

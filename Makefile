# Go1 motor-skills platform. `make install` once, then `make train` / `make test` / `make bench`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CHROMIUM := /usr/bin/chromium
export MUJOCO_GL ?= egl
export WANDB_MODE ?= offline

.PHONY: install test test-all train bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip wheel
	# torch first and pinned: the CPU build on disk (an unpinned torch pulls a CUDA build).
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# tests/test_web.py drives Debian's Chromium through Playwright (which never downloads a browser).
$(CHROMIUM):
	apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium

test: $(STAMP) $(CHROMIUM)
	$(BIN)/python -m pytest -q

test-all: $(STAMP) $(CHROMIUM)
	$(BIN)/python -m pytest -q -m ''

train: $(STAMP)
	$(BIN)/python -m platform.train +exp=multi_skill

bench: $(STAMP)
	$(BIN)/python -m platform.bench env --num-envs 256 --threads 2
	$(BIN)/python -m platform.bench train

clean:
	rm -rf $(VENV) outputs multirun wandb .pytest_cache

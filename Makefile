# Go1 motor-skills platform. `make install` once, then `make play` / `make train` / `make test` / `make bench`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CHROMIUM := /usr/bin/chromium
XVFB := /usr/bin/xdotool
export MUJOCO_GL ?= egl
export WANDB_MODE ?= offline

.PHONY: install test test-all train play bench clean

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

# tests/test_deploy.py presses a key in MuJoCo's native viewer on a virtual screen (Xvfb, xdotool).
$(XVFB):
	apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q xvfb xdotool

test: $(STAMP) $(CHROMIUM) $(XVFB)
	$(BIN)/python -m pytest -q

test-all: $(STAMP) $(CHROMIUM) $(XVFB)
	$(BIN)/python -m pytest -q -m ''

train: $(STAMP)
	$(BIN)/python -m platform.train +exp=multi_skill

# The shipped policy on the default script (conf/scenario/play.yaml), headless: outputs/play.mp4 and outputs/play.json.
play: $(STAMP)
	$(BIN)/python -m platform.play policies/go1_multi_skill --record outputs/play.mp4 --json outputs/play.json

bench: $(STAMP)
	$(BIN)/python -m platform.bench env --num-envs 256 --threads 2
	$(BIN)/python -m platform.bench train

clean:
	rm -rf $(VENV) outputs multirun wandb .pytest_cache

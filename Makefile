# Two commands for a fresh machine (see README): `make demo` and `make test`.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BROWSER_STAMP := $(VENV)/.browser
# What MuJoCo's headless (EGL) rendering and the figures need; the browser only the report's browser tests.
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri fonts-dejavu-core
APT_BROWSER := chromium
export MUJOCO_GL ?= egl

# Install the Debian packages among $(1) that are missing (with sudo unless root).
define apt_install
	@missing=$$(for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; fi; \
	fi
endef

.PHONY: setup demo test test-all bench policies clean

$(STAMP): pyproject.toml constraints.txt
	$(call apt_install,$(APT_PACKAGES))
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	touch $(STAMP)

$(BROWSER_STAMP): $(STAMP)
	$(call apt_install,$(APT_BROWSER))
	touch $(BROWSER_STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/vkbd simulate

test: $(BROWSER_STAMP)
	$(PY) -m pytest -q -n auto

test-all: $(BROWSER_STAMP)
	$(PY) -m pytest -q -n auto --runslow

# Both shipped policies from nothing, both conditions at once (one core each); see docs/training.md.
# Both with CrossQ and 128x128 networks on the default keyboard, shown the zone a press must land in;
# mid-air also with the sources' noise interval, spread starts and phrase-long episodes, the surface
# otherwise with the defaults (docs/decisions.md, "How the shipped policies are trained").
MIDAIR_TRAINING := --noise-interval 0.02 --hidden 128,128 --reset-spread 0.5 --reset-spread-stages 1 --episode-end phrase --snapshot-eval 20 --steps 400000,700000 --algorithm crossq --learning-rate 1e-3 --layout layouts/dudley2019-hex-fingertip.json --target-size zone
SURFACE_TRAINING := --hidden 128,128 --algorithm crossq --learning-rate 1e-3 --layout layouts/dudley2019-hex-fingertip.json --target-size zone --snapshot-eval 20 --steps 400000,600000
policies: $(STAMP)
	$(VENV)/bin/vkbd train --condition mid-air $(MIDAIR_TRAINING) --out runs/ship/mid-air --export policies/mid-air & m=$$!; \
	$(VENV)/bin/vkbd train --condition surface $(SURFACE_TRAINING) --out runs/ship/surface --export policies/surface & s=$$!; \
	wait $$m; a=$$?; wait $$s; b=$$?; exit $$((a | b))

bench: $(STAMP)
	$(PY) benchmarks/train_throughput.py
	$(PY) benchmarks/simulate_throughput.py

clean:
	rm -rf $(VENV) .pytest_cache

# The two commands of the README: `make test` and `make sweep`.
# Each creates .venv and installs what is missing; a stamp keyed on pyproject.toml keeps reruns quick.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.coevo-installed

CONFIG ?= default
OUT    ?=

.PHONY: install test gl lint bench basis sweep paper clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU torch first, so nothing below pulls a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

test: $(STAMP) gl
	PYTHONFAULTHANDLER=1 $(PY) -m pytest -q --durations=10

# coevo render and the report's frames draw offscreen through EGL (Mesa's software renderer without a GPU). Installed
# from Debian's registry where it is missing and apt-get may run; elsewhere install libegl1 libgl1-mesa-dri yourself.
gl:
	@ldconfig -p | grep -q 'libEGL.so.1 ' || { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	  apt-get update -q && apt-get install -y -q --no-install-recommends libegl1 libgl1-mesa-dri; } || \
	  echo "make: no libEGL and cannot install it: coevo render needs libegl1 + libgl1-mesa-dri (or MUJOCO_GL=osmesa)"

lint: $(STAMP)
	$(VENV)/bin/ruff check coevo tests
	$(VENV)/bin/ruff format --check coevo tests

bench: $(STAMP)
	$(VENV)/bin/coevo bench sim
	$(VENV)/bin/coevo bench train
	$(VENV)/bin/coevo bench eval
	$(VENV)/bin/coevo bench sweep
	$(VENV)/bin/coevo bench render

basis: $(STAMP)
	$(VENV)/bin/coevo basis

# The sweep: local Ray on this machine (loopback), or, with RAY_ADDRESS set (the head's dashboard, http://HEAD:8265),
# submitted to that cluster as a Ray job whose logs are followed (OUT must then be an absolute path on the cluster or
# a URI; token auth: cluster/README.md). make sweep CONFIG=debug is short.
sweep: $(STAMP)
ifneq ($(RAY_ADDRESS),)
	@case "$(OUT)" in /*|*://*) ;; *) echo "make sweep: with RAY_ADDRESS set, OUT must be an absolute path or a URI (a relative one lands in Ray's unpacked working copy and is lost)"; exit 2;; esac
endif
	$(VENV)/bin/coevo basis --config $(CONFIG) --if-missing
ifeq ($(RAY_ADDRESS),)
	$(VENV)/bin/coevo sweep --local --config $(CONFIG) $(if $(OUT),--out $(OUT))
else
	$(VENV)/bin/coevo sweep --submit --address "$(RAY_ADDRESS)" --config $(CONFIG) --out $(OUT)
endif

# The paper's whole matrix (coevo study paper: 60 runs of 3 M env steps), then its report. With RAY_ADDRESS (the
# cluster's job API) it is submitted there as a Ray job (OUT: an absolute path on the cluster or a URI); without it,
# it refuses with the estimated hours for this machine unless LOCAL=1.
PAPER_OUT ?= $(if $(OUT),$(OUT),results/study-paper)
paper: $(STAMP)
ifneq ($(RAY_ADDRESS),)
	@case "$(PAPER_OUT)" in /*|*://*) ;; *) echo "make paper: with RAY_ADDRESS set, OUT must be an absolute path or a URI"; exit 2;; esac
	$(VENV)/bin/coevo study paper --submit --address "$(RAY_ADDRESS)" --out $(PAPER_OUT)
else ifneq ($(LOCAL),1)
	@$(VENV)/bin/coevo study paper --plan --estimate | tail -n 4
	@echo "make paper: no RAY_ADDRESS; the estimate above is this machine's. LOCAL=1 make paper runs it here anyway."
	@exit 2
else
	$(VENV)/bin/coevo study paper --local --out $(PAPER_OUT)
endif
	$(VENV)/bin/coevo report $(PAPER_OUT) --frames 0

clean:
	rm -rf $(VENV) .pytest_cache

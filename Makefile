# The project's entry points. `make demo` and `make test` are the README's quickstart.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test demo lint paper bench bench-batch soak fuzz clean

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	@# Debian's python3 lacks ensurepip until python3-venv is installed: install it when root.
	test -x $(PY) || $(PYTHON) -m venv $(VENV) || { rm -rf $(VENV) && \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -q && apt-get install -y -q python3-venv; \
	  else echo "make venv: install python3-venv (e.g. sudo apt-get install python3-venv)"; \
	  exit 1; fi && $(PYTHON) -m venv $(VENV); }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

test: venv
	$(PY) -m pytest -q

lint: venv
	$(VENV)/bin/ruff check .

demo: venv
	$(PY) -m groundstation demo

paper: venv
	$(PY) -m groundstation paper --out-dir runs/paper

bench: venv
	$(PY) benchmarks/run.py

bench-batch: venv
	$(PY) benchmarks/batch.py

soak: venv
	$(PY) benchmarks/soak.py

# the fuzzing tests' longer campaign (tests/fuzz_campaign.py): FUZZ_SECONDS of rounds, each
# seeded from FUZZ_SEED (printed; give the same one to replay), figures said at the end
FUZZ_SECONDS ?= 600
ifndef FUZZ_SEED
FUZZ_SEED := $(shell date +%s)
endif
fuzz: venv
	@echo "make fuzz: FUZZ_SEED=$(FUZZ_SEED) FUZZ_SECONDS=$(FUZZ_SECONDS)"
	FUZZ_PROFILE=fuzz FUZZ_SEED=$(FUZZ_SEED) FUZZ_SECONDS=$(FUZZ_SECONDS) $(PY) -m pytest -q \
	  -p no:cacheprovider tests/test_fuzz_node.py tests/test_fuzz_sitl.py tests/test_fuzz_telemetry.py

clean:
	rm -rf $(VENV) runs .pytest_cache

# league_ms: `make test` and `make demo` are all a user types on a fresh clone.
# Both (re)run scripts/setup.sh when .venv is missing or older than pyproject.toml / setup.sh.

VENV  := .venv
STAMP := $(VENV)/.league-ms-stamp
PY    := $(VENV)/bin/python
PYTEST_ARGS ?=

.PHONY: test test-slow test-gpu gpu-bundle demo lint format setup clean

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

setup: $(STAMP)

# pytest exits 5 when the selected tier holds no test; that is not a failure of the tier.
test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS); rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests selected"; exit 0; fi; exit $$rc

test-slow: $(STAMP)
	$(PY) -m pytest -m slow $(PYTEST_ARGS)

# the gpu tier fails when any of its tests is skipped (tests/gpu_guard.py): a CUDA-less run is red
test-gpu: $(STAMP)
	$(PY) -m pytest -m gpu -p tests.gpu_guard $(PYTEST_ARGS)

# the offline bundle a bare CUDA machine needs (scripts/gpu_check.sh installs and runs it)
gpu-bundle: $(STAMP)
	$(PY) scripts/gpu_bundle.py

demo: $(STAMP)
	$(VENV)/bin/league-ms demo

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

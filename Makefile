# Two commands do all the set-up on a fresh clone:
#   make run    the main job on the embedded default (creates .venv/ and installs first)
#   make test   the test suite (creates .venv/ and installs first); .ci/run runs exactly this
# Everything else is optional.

PYTHON ?= $(shell command -v python3.12 2>/dev/null || echo python3.12)
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: run test bench bench-paper bench-paper-draws bench-paper-full venv clean-venv

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 12), sys.version' 2>/dev/null || \
	  { echo "cgtl_lr needs Python 3.12 (pinned in .python-version); set PYTHON=/path/to/python3.12"; exit 1; }
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/cgtl-demo

# One pytest-xdist worker a core, each with its share of torch's threads (tests/conftest.py):
# on the 2-vCPU machine 18 min 27 s against 26 min 4 s one test at a time (2026-12-22).
# One test at a time: .venv/bin/python -m pytest [PATH]
test: $(STAMP)
	$(VENV)/bin/python -m pytest -n auto --dist worksteal

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bench_sim.py
	$(VENV)/bin/python benchmarks/bench_pead.py
	$(VENV)/bin/python benchmarks/bench_policy.py

bench-paper: $(STAMP)
	$(VENV)/bin/cgtl-bench-paper --preset=reduced

# Three draws of the reduced preset (seeds 0, 1, 2; each resumable), pooled, and CGTL's checkpoints
# on each other's scenes: outputs/bench_draws.
bench-paper-draws: $(STAMP)
	$(VENV)/bin/cgtl-bench-paper --preset=reduced
	$(VENV)/bin/cgtl-bench-paper --preset=reduced --seed=1 --output_dir=outputs/bench_paper_seed1
	$(VENV)/bin/cgtl-bench-paper --preset=reduced --seed=2 --output_dir=outputs/bench_paper_seed2
	$(VENV)/bin/cgtl-bench-draws --cross='[cgtl]'

bench-paper-full: $(STAMP)
	$(VENV)/bin/cgtl-bench-paper --preset=full

clean-venv:
	rm -rf $(VENV)

# All targets go through scripts/setup.sh first; it is quick (~1 s) when nothing changed.
VENV := .venv

.PHONY: setup run test test-fast bench

setup:
	bash scripts/setup.sh

run: setup
	$(VENV)/bin/baltazar run

# Everything, integration and sim tests included. pytest's exit code is make's (5 = no tests = failure).
test: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/python -m pytest -q

test-fast: setup
	$(VENV)/bin/python -m pytest -q -m "not integration and not sim"

bench: setup
	$(VENV)/bin/baltazar bench transport
	$(VENV)/bin/baltazar bench body --repeat 3
	$(VENV)/bin/baltazar bench learner

# feseg: one command sets up and runs the main demo, one runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
MPIEXEC := $(VENV)/bin/mpiexec

.PHONY: setup demo test test-serial test-mpi lint

$(VENV)/.installed: pyproject.toml
	./scripts/setup.sh $(VENV)
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(VENV)/bin/feseg run demos/configs/binary_r2_25deg_mixed.toml --out out/main --plot

test: setup test-serial test-mpi

# the serial pass on two worker processes (pytest-xdist; one file per worker at a time, so
# module fixtures and compiled forms are reused within a file); the MPI pass on 2 ranks
test-serial: setup
	$(PY) -m pytest -q -n 2 --dist loadfile

test-mpi: setup
	$(MPIEXEC) -n 2 $(PY) -m mpi4py -m pytest -q -m mpi tests

lint: setup
	$(VENV)/bin/ruff check feseg tests demos benchmarks meshes

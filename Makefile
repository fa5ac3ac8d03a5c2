# Two-scale FEM x DEM driver: one interpreter (Debian's, the one YADE is built for), Debian packages only.
PYTHON ?= /usr/bin/python3
RUFF_VERSION ?= 0.17.7
TOOLS_VENV ?= .tools/venv
# Every Debian package the project needs, in one list (later issues add theirs here).
DEBS := yade python3-numpy python3-scipy python3-meshio python3-h5py python3-matplotlib \
        python3-mpi4py openmpi-bin python3-pytest python3-venv iproute2 libjemalloc2
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
PYTEST := $(PYTHON) -m pytest
export OMP_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: help deps test test-slow run figures bench bench-peer study batch lint clean

help:
	@echo "make run        run the default case and print where its figures are"
	@echo "make test       install missing Debian packages, then run the fast test suite"
	@echo "make test-slow  the fast suite plus the long checks"
	@echo "make figures    reproduce the paper's figures at the paper's sizes, with a report"
	@echo "make bench      run the benchmarks in bench/ (they print measured ratios)"
	@echo "make study      what accuracy costs in time: the sweep of bench/study.py (STUDY_ARGS=--quick)"
	@echo "make bench-peer ours side by side with YADE's own FEMxDEM (escript); PEER_ARGS=\"--discs 100 --strain 0.003\" is quick"
	@echo "make batch      run cases/paper.table with yade-batch (ports kept on loopback)"
	@echo "make lint       ruff, from a project-local tools venv"
	@echo "make deps       install the Debian packages that are missing (apt-get only if needed)"

deps:
	@missing=""; for p in $(DEBS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -z "$$missing" ]; then \
	  echo "make deps: all $(words $(DEBS)) Debian packages are installed; nothing to do"; \
	else \
	  echo "make deps: installing missing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $$missing; \
	fi

test: deps
	$(PYTEST) -m "not slow" tests

test-slow: deps
	$(PYTEST) tests

run: deps
	$(PYTHON) -m cases run biaxial-drained-lubricated --preset quick --out runs/default
	@echo "make run: figures in runs/default/*.png (fig3-drained.png), ParaView: runs/default/fields.xdmf"

# FIGURES_ARGS="--preset quick" gives a fast check of the whole chain at small sizes.
figures: deps
	$(PYTHON) -m cases figures --out runs/paper $(FIGURES_ARGS)
	@echo "make figures: report in runs/paper/REPORT.md"

# The benchmarks, one line each (each file's first docstring line), then all of them run; BENCH=NAME
# (e.g. BENCH=tangent for bench/bench_tangent.py) runs that one alone, BENCH=list none.
BENCHES := $(patsubst bench/bench_%.py,%,$(sort $(wildcard bench/bench_*.py)))
bench: deps
	@echo "make bench: the benchmarks in bench/ (BENCH=NAME runs one, BENCH=list only lists them):"
	@for b in $(BENCHES); do \
	  printf '  %-14s %s\n' "$$b" "$$($(PYTHON) -c 'import ast, sys; print((ast.get_docstring(ast.parse(open(sys.argv[1]).read())) or "").split(chr(10))[0])' bench/bench_$$b.py)"; \
	done
	@[ "$(BENCH)" = list ] || for b in $(if $(BENCH),$(BENCH),$(BENCHES)); do \
	  [ -f bench/bench_$$b.py ] || { echo "make bench: no benchmark $$b (bench/bench_$$b.py); the list is above"; exit 2; }; \
	  echo "== bench/bench_$$b.py"; PYTHONPATH=$(CURDIR) $(PYTHON) bench/bench_$$b.py || exit 1; \
	done

# STUDY_ARGS="--quick" (a few minutes), "--only n_discs delta", "--out DIR".
study: deps
	$(PYTHON) -m bench.study $(STUDY_ARGS)

# Not part of `make test`: installs python3-escript (the peer's FEM) when missing, then runs both codes.
bench-peer: deps
	@dpkg-query -W -f='$${Status}' python3-escript 2>/dev/null | grep -q "install ok installed" || { \
	  echo "make bench-peer: installing python3-escript"; \
	  $(SUDO) apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends python3-escript; }
	PYTHONPATH=$(CURDIR) $(PYTHON) -m bench.peer $(PEER_ARGS)

batch: deps
	$(PYTHON) -m cases batch cases/paper.table --out runs/batch --jobs 1 --job-threads 1

$(TOOLS_VENV)/bin/ruff:
	$(PYTHON) -m venv $(TOOLS_VENV)
	$(TOOLS_VENV)/bin/pip install -q ruff==$(RUFF_VERSION)

lint: deps $(TOOLS_VENV)/bin/ruff
	$(TOOLS_VENV)/bin/ruff check .
	$(TOOLS_VENV)/bin/ruff format --check .

clean:
	rm -rf .pytest_cache .tools .cache runs

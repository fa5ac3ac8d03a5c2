# Two-scale FEM x DEM driver: one interpreter (Debian's, the one YADE is built for), Debian packages only.
PYTHON ?= /usr/bin/python3
RUFF_VERSION ?= 0.17.7
TOOLS_VENV ?= .tools/venv
# Every Debian package the project needs, in one list (later issues add theirs here).
DEBS := yade python3-numpy python3-scipy python3-meshio python3-h5py python3-matplotlib \
        python3-mpi4py openmpi-bin python3-pytest python3-venv python3-setuptools iproute2 libjemalloc2
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
PYTEST := $(PYTHON) -m pytest
export OMP_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: help deps test test-slow run figures validation bench bench-peer study batch meshes lint clean

help:
	@echo "make run        run the default case and print where its figures are"
	@echo "make test       install missing Debian packages, then run the fast test suite"
	@echo "make test-slow  the fast suite plus the long checks"
	@echo "make figures    reproduce the paper's figures at the paper's sizes, with a report (runs/paper)"
	@echo "make validation rewrite docs/validation/ from the results in runs/ (make figures, study, bench-peer)"
	@echo "make bench      run the benchmarks in bench/ (they print measured ratios)"
	@echo "make study      what accuracy costs in time: the sweep of bench/study.py (STUDY_ARGS=--quick)"
	@echo "make bench-peer ours side by side with YADE's own FEMxDEM (escript); PEER_ARGS=\"--discs 100 --strain 0.003\" is quick"
	@echo "make batch      run cases/paper.table with yade-batch (ports kept on loopback)"
	@echo "make meshes     regenerate the shipped gmsh meshes (cases/meshes/*.msh) from their .geo files"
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
	@echo "make figures: report in runs/paper/REPORT.md; make validation writes docs/validation/paper.md from it"

# The validation pages from the folders the tools write; a page whose folder is missing is kept as it is.
PAPER_RUNS ?= runs/paper
CROSSCHECK_RUNS ?= runs/crosscheck
# LOCALISING_RUNS: a folder of run folders of the localising case, one row of its page each.
LOCALISING_RUNS ?= runs/localising
STUDY_RUNS ?= runs/study
PEER_RUNS ?= runs/bench-peer
# $(call page,FILES THAT MUST EXIST,PAGE,COMMAND)
page = @if ls $(1) >/dev/null 2>&1; then $(3); else echo "make validation: no $(1): docs/validation/$(2) kept"; fi

validation: deps
	$(call page,$(PAPER_RUNS)/REPORT.md,paper.md,$(PYTHON) -m cases.validation paper --from $(PAPER_RUNS))
	$(call page,$(PAPER_RUNS)/REPORT.md $(CROSSCHECK_RUNS)/provenance.json,cross-checks.md,\
	  $(PYTHON) -m cases.validation cross-checks --from $(PAPER_RUNS) --native $(CROSSCHECK_RUNS))
	$(call page,$(LOCALISING_RUNS)/*/config.toml,localising.md,\
	  $(PYTHON) -m cases.validation localising --from $(wildcard $(LOCALISING_RUNS)/*))
	$(call page,$(STUDY_RUNS)/study.csv,study.md,$(PYTHON) -m bench.study page --from $(STUDY_RUNS))
	$(call page,$(PEER_RUNS)/bench-peer.md,peer.md,PYTHONPATH=$(CURDIR) $(PYTHON) -m bench.peer.page --from $(PEER_RUNS))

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

# STUDY_ARGS="--quick" (a few minutes), "--only n_discs delta", "--out DIR"; make validation writes its page.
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

# Not part of `make test`: the shipped .msh files let a user run without gmsh; this installs gmsh when
# missing and writes every cases/meshes/NAME.msh from NAME.geo (gmsh's 2.2 format, which meshio reads).
MESH_GEOS := $(wildcard cases/meshes/*.geo)
meshes:
	@command -v gmsh >/dev/null || { echo "make meshes: installing gmsh"; \
	  $(SUDO) apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends gmsh; }
	@for g in $(MESH_GEOS); do gmsh -2 -format msh22 "$$g" -o "$${g%.geo}.msh" >/dev/null && echo "make meshes: $${g%.geo}.msh"; done

# docs/reference/settings.md from the settings' dataclasses (their field docstrings); a test fails when it is stale.
.PHONY: reference
reference:
	$(PYTHON) -m cases.reference

$(TOOLS_VENV)/bin/ruff:
	$(PYTHON) -m venv $(TOOLS_VENV)
	$(TOOLS_VENV)/bin/pip install -q ruff==$(RUFF_VERSION)

lint: deps $(TOOLS_VENV)/bin/ruff
	$(TOOLS_VENV)/bin/ruff check .
	$(TOOLS_VENV)/bin/ruff format --check .

clean:
	rm -rf .pytest_cache .tools .cache runs

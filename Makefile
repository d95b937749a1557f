# gsv developer commands. Each target bootstraps its virtual environment itself.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# 'make test' and CI install the versions main was tested with (constraints.txt)
PIP_CONSTRAINTS := -c constraints.txt

.PHONY: test test-fast test-python demo demo-deploy bench lint clean test-latest test-min constraints docs

# the editable install also builds the compiled core (gsv._core, in place into src/gsv/): it is
# redone when CMakeLists.txt or a C++ source changes, so a stale extension cannot go unnoticed
$(STAMP): pyproject.toml constraints.txt CMakeLists.txt $(wildcard src/gsv/_native/*)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(PIP_CONSTRAINTS) -e '.[test,urdf-oracle]'
	touch $(STAMP)

lint: $(STAMP)
	$(PY) -m ruff check src tests examples benchmarks docs/_ext
	$(PY) -m mypy
	$(VENV)/bin/lint-imports

# lint and the suite run side by side (the suite on two xdist workers, each stealing the
# other's queued tests when idle); make fails when either fails.
# pytest caches its rewritten test modules as bytecode (Python's default); a shell that sets
# PYTHONDONTWRITEBYTECODE would make every worker rewrite every module again on each run.
# One BLAS thread per process: the suite's matrices are small (at most 60x60), and with two
# workers beside lint on two cores, OpenBLAS's extra threads only spin (48 instead of 97 CPU-s,
# 26 instead of 50 s; tests/conftest.py sets the same default for a bare pytest run).
SUITE := env -u PYTHONDONTWRITEBYTECODE OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n 2 \
	--dist worksteal

test: $(STAMP)
	@$(MAKE) --no-print-directory lint & lint=$$!; \
	$(SUITE); tests=$$?; \
	wait $$lint; linted=$$?; \
	test $$tests -eq 0 -a $$linted -eq 0

# A quick loop while editing: ruff and the suite without its slow tier (OS processes, servers,
# seeded fault runs, Monte Carlo, examples as programs: tests/conftest.py SLOW). `make test`
# and CI run everything.
test-fast: $(STAMP)
	$(PY) -m ruff check src tests examples benchmarks docs/_ext
	$(SUITE) -m "not slow"

# The same suite on the pure-Python path (the compiled kernel switched off: the reference, and
# what runs where no compiler built gsv._core); CI runs it after `make test`.
test-python: $(STAMP)
	GSV_PURE_PYTHON=1 $(SUITE)

demo: $(STAMP)
	$(PY) examples/rover_arm.py

# the rover arm split into two deployments: ground and rover as two OS processes over Zenoh on
# 127.0.0.1, the ground killed with SIGKILL halfway and restarted from its store
demo-deploy: $(STAMP)
	$(PY) examples/deploy_rover.py

bench: $(STAMP)
	bash benchmarks/setup_peers.sh
	$(PY) -m pip install --quiet $(PIP_CONSTRAINTS) -e '.[test,urdf-oracle,bench]'
	$(PY) benchmarks/run.py
	# gsv.io's readers against the libraries their users have (jplephem, oem, pinocchio, rosbags)
	$(PY) benchmarks/io_spice.py | tee benchmarks/results/io_spice.txt
	$(PY) benchmarks/io_ccsds.py | tee benchmarks/results/io_ccsds.txt
	test ! -f benchmarks/io_robot.py || $(PY) benchmarks/io_robot.py | tee benchmarks/results/io_robot.txt
	# deployments between two processes over Zenoh on 127.0.0.1, and the transport's own floor
	$(PY) benchmarks/deploy_floor.py | tee benchmarks/results/deploy_floor.txt
	$(PY) benchmarks/deploy.py | tee benchmarks/results/deploy.txt
	# each script also wrote benchmarks/results/<name>.json; the docs' tables are rendered from
	# those (docs/_ext/benchtables.py at each `make docs`); printed here as a check of the files
	$(PY) benchmarks/tables.py

# The documentation site (Sphinx + MyST, docs/conf.py) into docs/_build/html, warnings as
# errors, from a fresh environment each time (an incremental build would not repeat the
# warnings of pages it does not reread). The docs extra is installed beside the test one,
# pinned by constraints.txt, without reinstalling gsv itself (no rebuild of the compiled core).
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet $(PIP_CONSTRAINTS) $$($(PY) -c "import tomllib; \
	  print(' '.join(tomllib.load(open('pyproject.toml', 'rb'))['project'] \
	  ['optional-dependencies']['docs']))")
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(PY) -m sphinx -E -W --keep-going -b html docs docs/_build/html

# The suite against the newest releases of everything (no constraints), in .venv-latest.
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade -e '.[test,urdf-oracle]'
	env -u PYTHONDONTWRITEBYTECODE OPENBLAS_NUM_THREADS=1 .venv-latest/bin/python -m pytest -q -n 2 --dist worksteal -p no:cacheprovider

# The suite against the declared minimum versions (constraints-min.txt), in .venv-min.
test-min:
	rm -rf .venv-min
	$(PYTHON) -m venv .venv-min
	.venv-min/bin/python -m pip install --quiet --upgrade pip
	.venv-min/bin/python -m pip install --quiet -c constraints-min.txt -e '.[test]'
	env -u PYTHONDONTWRITEBYTECODE OPENBLAS_NUM_THREADS=1 .venv-min/bin/python -m pytest -q -n 2 --dist worksteal -p no:cacheprovider

# Refresh constraints.txt from the newest releases once test-latest and test-min have passed.
constraints: test-latest test-min
	{ sed -n '1,2p' constraints.txt; .venv-latest/bin/python -m pip freeze --exclude-editable \
	  | grep -v '^-e'; } > constraints.txt.new && mv constraints.txt.new constraints.txt

clean:
	rm -rf $(VENV) .venv-latest .venv-min build dist .pytest_cache .mypy_cache .ruff_cache docs/_build \
	  src/gsv/_core.*.so CMakeCache.txt CMakeFiles CMakeInit.txt cmake_install.cmake build.ninja \
	  .ninja_deps .ninja_log .skbuild-info.json compile_commands.json install_manifest.txt \
	  libnanobind*.a .cmake

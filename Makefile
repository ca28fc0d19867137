# Two commands on a fresh machine (Python 3.11 and the package registries):
#   make demo   - create .venv, install meshdmp, run the main job on built-in defaults
#   make test   - create .venv, install meshdmp with test extras, run the test suite
PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed
# requirements.lock pins the exact version of every runtime and dev dependency (and of pip,
# setuptools and wheel); pyproject.toml keeps the compatible ranges for people who install
# meshdmp into an environment of their own. The install takes the lock as it is (--no-deps:
# nothing is resolved, so a fresh clone gets what CI tested), builds meshdmp with the locked
# setuptools (--no-build-isolation), then `pip check` fails if the lock misses a dependency;
# last, numba's on-disk cache is warmed (every fit, plan and stream kernel compiled once), so
# the first request to a fresh installation's server costs what the second does ($(WARM) below).
LOCK := requirements.lock

$(STAMP): pyproject.toml $(LOCK)
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --no-deps -r $(LOCK)
	$(VENV)/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(VENV)/bin/python -m pip check
	touch $(STAMP)

# numba caches each compiled kernel beside its source, checked against that one file only: after a
# pull that changed or renamed a kernel's callee, an old cache entry loads stale code (or fails,
# e.g. ModuleNotFoundError for a renamed module). So when a file defining cached kernels (or the
# warm-up's list) changes, the tree's caches are dropped and every kernel is compiled anew.
KERNEL_SOURCES := $(shell grep -l 'cache=True' meshdmp/*.py client/robot/*.py) server/warm.py \
  client/warm.py
WARM := $(VENV)/.warm
$(WARM): $(STAMP) $(KERNEL_SOURCES)
	find meshdmp client -name '*.nbi' -delete -o -name '*.nbc' -delete
	$(VENV)/bin/python -m meshdmp.server.warm
	$(VENV)/bin/python -m meshdmp.client.warm
	touch $(WARM)

# The independent ROS 2-over-Zenoh peer of the ROS 2 tests (PyPI zenoh-ros2-sdk) in a venv of
# its own: it installs top-level `messages` and `scripts` packages that do not belong in .venv.
ROS2_VENV := .venv-ros2
ROS2_STAMP := $(ROS2_VENV)/.installed

$(ROS2_STAMP): requirements-ros2.lock
	test -x $(ROS2_VENV)/bin/python || $(PYTHON) -m venv $(ROS2_VENV)
	$(ROS2_VENV)/bin/python -m pip install --quiet --no-deps -r requirements-ros2.lock
	$(ROS2_VENV)/bin/python -m pip check
	touch $(ROS2_STAMP)

# Re-resolve pyproject.toml's ranges to today's newest versions in a scratch venv and write
# them to requirements.lock, and the ROS 2 test peer's to requirements-ros2.lock. Then check the
# result: `git diff requirements*.lock`, and `make test` (the stamps depend on the locks, so it
# reinstalls from the new pins).
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	.lock-venv/bin/python -m pip install --quiet '.[dev]'
	{ sed -n '/^#/p' $(LOCK); .lock-venv/bin/python -m pip freeze --all --exclude meshdmp \
	  | LC_ALL=C sort -f; } > $(LOCK).new && mv $(LOCK).new $(LOCK)
	rm -rf .lock-venv build
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet zenoh-ros2-sdk
	{ sed -n '/^#/p' requirements-ros2.lock; .lock-venv/bin/python -m pip freeze --all \
	  | grep -v '^setuptools==\|^wheel==' | LC_ALL=C sort -f; } > requirements-ros2.lock.new \
	  && mv requirements-ros2.lock.new requirements-ros2.lock
	rm -rf .lock-venv
	@echo "requirements.lock and requirements-ros2.lock rewritten: review 'git diff requirements*.lock', then 'make test'"

.PHONY: setup demo test bench measurements typecheck chromium postgresql debootstrap docker-check lock
setup: $(WARM) chromium postgresql

# the browser GUI's test drives Debian's chromium headless (Playwright, no browser download)
chromium:
	@if [ -x /usr/bin/chromium ]; then :; \
	elif [ "$$(id -u)" = 0 ]; then \
	  apt-get -o DPkg::Lock::Timeout=300 update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=300 install -y -qq chromium; \
	else echo "make: /usr/bin/chromium is missing (the GUI test needs it): sudo apt-get install chromium" >&2; fi

# the PostgreSQL skill store's tests start a real server of their own (initdb + pg_ctl in a
# temporary directory, tests/integration/_postgres.py): Debian's postgresql binaries
postgresql:
	@if ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ]; then \
	  apt-get -o DPkg::Lock::Timeout=300 update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=300 install -y -qq postgresql openssl; \
	else echo "make: PostgreSQL is missing (the skill-store tests need it): sudo apt-get install postgresql" >&2; fi

# docker/base.sh makes the base image with debootstrap when python:3.11-slim cannot be pulled
debootstrap:
	@if command -v debootstrap >/dev/null 2>&1 || [ -x /usr/sbin/debootstrap ]; then :; \
	elif [ "$$(id -u)" = 0 ]; then \
	  apt-get -o DPkg::Lock::Timeout=300 update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=300 install -y -qq debootstrap; \
	else echo "make: debootstrap is missing (docker/base.sh needs it when python:3.11-slim cannot be pulled): sudo apt-get install debootstrap" >&2; fi

demo: $(WARM)
	$(VENV)/bin/meshdmp demo

# the type check first (about 30 s), then the suite
test: $(WARM) $(ROS2_STAMP) chromium postgresql typecheck
	$(VENV)/bin/python -m pytest -q

# mypy, default mode on the whole package, --strict on meshdmp.protocol and meshdmp.server
# ([tool.mypy] in pyproject.toml). mypy cannot follow the package-dir mapping of the editable
# install (meshdmp.protocol is protocol/, ...), so it checks the package as setuptools lays it
# out: a strict editable build (PEP 660) writes build/__editable__.meshdmp-VERSION-py3-none-any/,
# the installed tree as links to the sources, from pyproject's packages, package-dir and
# package-data alone (rebuilt each run: new files are seen, a subpackage missing from
# `packages` fails here as it would fail installed; error paths are links that open the sources).
typecheck: $(STAMP)
	rm -rf .typecheck build/__editable__.meshdmp-* && mkdir .typecheck
	$(VENV)/bin/python -c "import setuptools.build_meta as b; \
	  b.build_editable('.typecheck', {'editable_mode': 'strict'})" >.typecheck/build.log 2>&1 \
	  || { cat .typecheck/build.log; exit 1; }
	MYPYPATH="$$(echo build/__editable__.meshdmp-*)" $(VENV)/bin/mypy

bench: $(WARM)
	$(VENV)/bin/python -m pytest -q -s tests/benchmarks

# docs/measurements.md, the generated page of measured tables: these benchmarks print their tables
# and write each onto the page, stamped with the command, the commit and the machine
# (tests/benchmarks/measurements.py); then `meshdmp paper --quick`'s tables (bench_paper.py).
# About 12 minutes on 2 quiet cores (first_request alone 3: three servers, two of them compiling
# every kernel into an empty cache); run it on a quiet one. Any other benchmark adds its tables
# the same way: MESHDMP_MEASUREMENTS=1 .venv/bin/python -m pytest -q -s tests/benchmarks/bench_NAME.py
MEASUREMENTS := table1 exact_log_accuracy log_query scaling moving_centre rollout fit_recording \
  preflight plan_wire service service_load bridge iiwa mesh_repair first_request
measurements: $(WARM)
	MESHDMP_MEASUREMENTS=1 $(VENV)/bin/python -m pytest -q -s $(MEASUREMENTS:%=tests/benchmarks/bench_%.py)
	MESHDMP_MEASUREMENTS=1 MESHDMP_BENCH_PAPER_QUICK=1 $(VENV)/bin/python -m pytest -q -s tests/benchmarks/bench_paper.py

# the image, the compose stack and a stream to the bridge in real containers (needs a Docker
# engine; not part of `make test`): docker/check.sh, its output in docker/README.md
docker-check: $(STAMP) debootstrap
	MESHDMP_PYTHON=$(CURDIR)/$(VENV)/bin/python bash docker/check.sh

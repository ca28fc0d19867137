# Two commands on a fresh machine (Python 3.11 and the package registries):
#   make demo   - create .venv, install meshdmp, run the main job on built-in defaults
#   make test   - create .venv, install meshdmp with test extras, run the test suite
PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

.PHONY: setup demo test bench typecheck chromium docker-check
setup: $(STAMP) chromium

# the browser GUI's test drives Debian's chromium headless (Playwright, no browser download)
chromium:
	@if [ -x /usr/bin/chromium ]; then :; \
	elif [ "$$(id -u)" = 0 ]; then \
	  apt-get -o DPkg::Lock::Timeout=300 update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=300 install -y -qq chromium; \
	else echo "make: /usr/bin/chromium is missing (the GUI test needs it): sudo apt-get install chromium" >&2; fi

demo: $(STAMP)
	$(VENV)/bin/meshdmp demo

# the type check first (about 30 s), then the suite
test: $(STAMP) chromium typecheck
	$(VENV)/bin/python -m pytest -q

# mypy, default mode on the whole package, --strict on meshdmp.protocol and meshdmp.server
# ([tool.mypy] in pyproject.toml). mypy cannot follow the package-dir mapping of the editable
# install (meshdmp.protocol is protocol/, ...), so the package is laid out as installed, as
# symlinks under .typecheck/ (rebuilt each run: new files are seen).
typecheck: $(STAMP)
	rm -rf .typecheck && mkdir -p .typecheck/meshdmp
	for f in meshdmp/*; do ln -s ../../$$f .typecheck/meshdmp/; done
	for p in protocol server client; do ln -s ../../$$p .typecheck/meshdmp/$$p; done
	$(VENV)/bin/mypy

bench: $(STAMP)
	$(VENV)/bin/python -m pytest -q -s tests/benchmarks

# the image, the compose stack and a stream to the bridge in real containers (needs a Docker
# engine; not part of `make test`): docker/check.sh, its output in docker/README.md
docker-check: $(STAMP)
	MESHDMP_PYTHON=$(CURDIR)/$(VENV)/bin/python bash docker/check.sh

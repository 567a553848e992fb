# Two commands do everything on a fresh machine:
#   make quickstart   set up .venv (Python 3.12) if needed, then run the main job
#   make test         set up .venv if needed, then run the fast test suite (about 10 minutes on 2 cores)
# and one more runs everything, the end-to-end CLI tests included:
#   make test-all     (about 25 minutes)
VENV ?= .venv
STAMP := $(VENV)/.kadp-installed
PYTEST := $(VENV)/bin/python -m pytest

.PHONY: quickstart test test-e2e test-all setup clean

$(STAMP): pyproject.toml scripts/bootstrap.sh
	scripts/bootstrap.sh $(VENV)
	touch $(STAMP)

setup: $(STAMP)

quickstart: $(STAMP)
	$(VENV)/bin/kadp-quickstart --resume-training --overwrite-training

test: $(STAMP)
	$(PYTEST)

# Only the end-to-end tests that `make test` leaves out.
test-e2e: $(STAMP)
	$(PYTEST) -m e2e

test-all: test test-e2e

clean:
	rm -rf $(VENV) .pytest_cache

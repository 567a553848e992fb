# Two commands do everything on a fresh machine:
#   make quickstart   set up .venv (Python 3.12) if needed, then run the main job
#   make test         set up .venv if needed, then run the test suite
VENV ?= .venv
STAMP := $(VENV)/.kadp-installed

.PHONY: quickstart test setup clean

$(STAMP): pyproject.toml scripts/bootstrap.sh
	scripts/bootstrap.sh $(VENV)
	touch $(STAMP)

setup: $(STAMP)

quickstart: $(STAMP)
	$(VENV)/bin/kadp-quickstart --overwrite-training

test: $(STAMP)
	$(VENV)/bin/python -m pytest

clean:
	rm -rf $(VENV) .pytest_cache

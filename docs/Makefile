# `make -C docs html`: the site, warnings as errors (docs/build.sh does the same from a clean state).
SPHINXBUILD ?= sphinx-build
SPHINXOPTS  ?= -W --keep-going

.PHONY: html clean
html:
	$(SPHINXBUILD) $(SPHINXOPTS) -b html . _build/html

clean:
	rm -rf _build api/generated auto_examples jupyter_execute tutorials

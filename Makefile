# The README's two commands (demo, test) and the FMU build. Each target sets up .venv on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo reproduce test fmu clean

# the C core is compiled into the package at install: re-install when its sources change
CORE_SRC := $(wildcard fmu/src/fto_*.[ch] fmu/src/python/*.c)

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

# the package's bytecode compiled at install, as pip does for a wheel (an editable install does not, and
# under PYTHONDONTWRITEBYTECODE every `fto-fmi` run would compile its ~70 modules anew: ~0.35 CPU-s per run)
$(STAMP): $(PY) pyproject.toml setup.py $(CORE_SRC)
	$(PY) -m pip install -q -e '.[dev,urdf,parquet]'
	$(PY) -m compileall -q fto_fmi > /dev/null
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/fto-fmi analyze logs/paper.mcap --out out/analyze

# the paper's Table 1 and Figures 3-4
reproduce: $(STAMP)
	$(VENV)/bin/fto-fmi reproduce --seeds 5 --out out/reproduce

# on every core (pytest-xdist; PYTEST_WORKERS=0 runs in this process); tests/conftest.py keeps a module's
# module-scoped fixtures on one worker and starts the longest tests first (its SLOW_FIRST; --no-loadscope-reorder
# keeps that order instead of the biggest groups first). The suite builds the four FMUs itself, once per run, beside the other
# builds (fmu/dist is used when `make fmu` made it from the current sources): not first on one core
PYTEST_WORKERS ?= auto
# Bytecode caches on (PYTHONDONTWRITEBYTECODE unset): else every worker re-rewrites every test module's asserts
# and every CLI subprocess compiles the package anew (collection 10 -> 4 CPU-s per worker)
test: $(STAMP)
	env -u PYTHONDONTWRITEBYTECODE $(PY) -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder

# the four FMUs (FtoObserver, TwoLinkArm × FMI 2.0, FMI 3.0) into fmu/dist; skipped when up to date
fmu: $(STAMP)
	$(PY) tools/build_fmu.py --out fmu/dist

clean:
	rm -rf $(VENV) out build *.egg-info

# srg: `make test` and `make table1` create the virtual environment themselves on a fresh clone.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# The stamp is keyed to pyproject.toml and requirements.lock: editing either reinstalls.
STAMP  := $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib;print(hashlib.sha256(open('pyproject.toml','rb').read()+open('requirements.lock','rb').read()).hexdigest()[:12])")
PRESET   ?= cpu
SIMS     ?= mujoco
TASKS    ?=
VARIANTS ?=
CORES    ?=
ALLOW_DIRTY ?=
DEVICE   ?= auto

export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

# The stages, their order, what is already done and how the cores are shared are `srg pipeline`'s
# (srg/pipeline/); each target names a goal. TASKS and VARIANTS empty: every registered one;
# CORES empty: this machine's. Training and sweeping need committed code; ALLOW_DIRTY=1 runs
# them from a changed tree for development, and its rows read <commit>+dirty. DEVICE: where
# the networks run (auto: CUDA when there is a GPU, else the CPU; cpu; cuda; cuda:N).
PIPELINE = $(PY) -m srg pipeline --preset $(PRESET) --sims "$(SIMS)" --tasks "$(TASKS)" --variants "$(VARIANTS)" \
	--device $(DEVICE) $(if $(CORES),--cores $(CORES)) $(if $(ALLOW_DIRTY),--allow-dirty)

.PHONY: venv test table1 crosssim demos perception strips bench clean-venv

$(STAMP): pyproject.toml requirements.lock
	@rm -f $(VENV)/.installed-*
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# every version pinned by requirements.lock (torch/torchvision from the local wheel cache)
	$(PY) -m pip install --quiet -c requirements.lock -e '.[test]'
	@touch $@

venv: $(STAMP)

# The tests spread over TEST_JOBS processes (pytest-xdist), by default the 2 cores CI has: on a
# 2-core AVX2 EPYC the suite took 587 s so, against 1087 s in one process
# (results/bench/make_test.json). TEST_JOBS=0 runs them all in pytest's own process.
TEST_JOBS ?= 2

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_JOBS)

# demos -> perception models -> every variant trained -> exposure sweep -> report, per simulator
table1: $(STAMP)
	$(PIPELINE) table1

# table1's stages in both simulators, and every model swept in the other one as soon as it is
# trained, the floors and ceilings, the pixel comparison and results/<preset>/crosssim.{md,csv}
crosssim: SIMS = mujoco pybullet
crosssim: $(STAMP)
	$(PIPELINE) crosssim

demos: $(STAMP)
	$(PIPELINE) demos

# perception models trained where missing, then measured across the ten exposures
perception: $(STAMP)
	$(PIPELINE) perception

strips: $(STAMP)
	$(PIPELINE) strips

bench: $(STAMP)
	$(PY) -m srg bench sim --preset $(PRESET)
	$(PY) -m srg bench perception --preset $(PRESET)
	$(PY) -m srg bench policy --preset $(PRESET)
	$(PY) -m srg bench train --preset $(PRESET)
	$(PY) -m srg bench eval --preset $(PRESET)

clean-venv:
	rm -rf $(VENV)

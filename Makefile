# srg: `make test` and `make table1` create the virtual environment themselves on a fresh clone.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# The stamp is keyed to pyproject.toml: editing the dependencies reinstalls them.
STAMP  := $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib;print(hashlib.sha256(open('pyproject.toml','rb').read()).hexdigest()[:12])")
PRESET ?= cpu
SIMS   ?= mujoco

export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: venv test table1 demos perception strips bench clean-venv

$(STAMP): pyproject.toml
	@rm -f $(VENV)/.installed-*
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch/torchvision are pinned in pyproject.toml; pip takes them from the local wheel cache
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# Demonstrations for every registered task in every simulator of SIMS (skips recorded episodes).
demos: $(STAMP)
	@for sim in $(SIMS); do for task in $$($(PY) -c "from srg.tasks import TASKS; print(' '.join(TASKS.names()))"); do \
		$(PY) -m srg demos --task $$task --sim $$sim --preset $(PRESET) || exit 1; done; done

# Perception models for every task and simulator: train what is not trained yet, then measure
# both across the ten exposures (results/$(PRESET)/<sim>/perception_{depth,grasp}.csv).
perception: demos
	@for sim in $(SIMS); do for task in $$($(PY) -c "from srg.tasks import TASKS; print(' '.join(TASKS.names()))"); do \
		dir=runs/$(PRESET)/$$sim/$$task/perception; \
		test -f $$dir/depth_student.pt || $(PY) -m srg perception train-depth --task $$task --sim $$sim --preset $(PRESET) || exit 1; \
		test -f $$dir/grasp_detector.pt || $(PY) -m srg perception train-grasp --task $$task --sim $$sim --preset $(PRESET) || exit 1; \
		$(PY) -m srg perception eval --kind depth --task $$task --sim $$sim --preset $(PRESET) > /dev/null || exit 1; \
		$(PY) -m srg perception eval --kind grasp --task $$task --sim $$sim --preset $(PRESET) > /dev/null || exit 1; \
		done; done

# Table 1 = demos -> perception models -> training -> exposure sweep -> report. The stages after
# perception (policy, sweep, report) are not built yet; until they are, this target runs the
# stages that exist and then stops with an error rather than print a table it did not compute.
table1: perception
	@echo "make table1: demos and perception models are under data/$(PRESET)/ and runs/$(PRESET)/; the policy" >&2
	@echo "training, exposure sweep and report stages are not implemented yet (see the open issues)," >&2
	@echo "so there is no Table 1 to print." >&2
	@exit 1

strips: $(STAMP)
	@for sim in mujoco pybullet; do \
		$(PY) -m srg exposure-strip --task pickbig --sim $$sim --preset $(PRESET) --out results/exposure_strips/pickbig_$$sim.png || exit 1; done

bench: $(STAMP)
	$(PY) -m srg bench sim --preset $(PRESET)
	$(PY) -m srg bench perception --preset $(PRESET)

clean-venv:
	rm -rf $(VENV)

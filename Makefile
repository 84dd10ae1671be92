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
# The two models are independent and each trains on one thread, so they train side by side.
perception: demos
	@for sim in $(SIMS); do for task in $$($(PY) -c "from srg.tasks import TASKS; print(' '.join(TASKS.names()))"); do \
		dir=runs/$(PRESET)/$$sim/$$task/perception; depth=; grasp=; \
		test -f $$dir/depth_student.pt || { $(PY) -m srg perception train-depth --task $$task --sim $$sim --preset $(PRESET) & depth=$$!; }; \
		test -f $$dir/grasp_detector.pt || { $(PY) -m srg perception train-grasp --task $$task --sim $$sim --preset $(PRESET) & grasp=$$!; }; \
		test -z "$$depth" || wait $$depth || { echo "train-depth failed ($$sim $$task)"; kill $$grasp 2>/dev/null; exit 1; }; \
		test -z "$$grasp" || wait $$grasp || { echo "train-grasp failed ($$sim $$task)"; exit 1; }; \
		for kind in depth grasp; do res=results/$(PRESET)/$$sim/perception_$$kind.csv; \
			test $$res -nt $$dir/grasp_detector.pt -a $$res -nt $$dir/depth_student.pt || \
			$(PY) -m srg perception eval --kind $$kind --task $$task --sim $$sim --preset $(PRESET) > /dev/null || exit 1; \
		done; \
		done; done

# Table 1 = demos -> perception models -> every variant trained on every task -> exposure sweep
# -> report, per simulator of SIMS. Variants go in the paper's order (DP first), then the others,
# TRAIN_JOBS at a time (default one per core), each group swept as soon as it is trained, so a
# run cut short has the baseline before its ablations. The trainings of a group run side by
# side on CORES / TRAIN_JOBS threads each: torch's CPU training gets more from a core on one
# thread than from two cores on two (`srg bench train`, medians of 3 rounds on a 2-core
# machine: two one-thread trainings side by side made 1.39x the steps per second of one
# two-thread training for DP, 1.45x for Ours), and a lone last one gets every core. Each
# stage skips what is done: a trained model is resumed (a no-op when complete), the sweep skips
# episodes already in episodes.csv, the report is recomputed from episodes.csv. A model whose
# sweep is complete in episodes.csv is not trained again, so a committed episodes.csv carries a
# run across machines that do not keep runs/. Each training writes its output to train.out
# beside its checkpoint.
CORES      := $(shell nproc 2>/dev/null || echo 1)
TRAIN_JOBS ?= $(CORES)

table1: perception
	@for sim in $(SIMS); do \
		for task in $$($(PY) -c "from srg.tasks import TASKS; print(' '.join(TASKS.names()))"); do \
		todo=; \
		for v in $$($(PY) -c "from srg.variants import VARIANTS, in_paper_order; print(' '.join(in_paper_order(VARIANTS.names())))"); do \
			if $(PY) -m srg eval --task $$task --sim $$sim --variant $$v --preset $(PRESET) --check > /dev/null; then \
				echo "$$sim $$task $$v: sweep complete in episodes.csv"; else todo="$$todo $$v"; fi; \
		done; \
		set -- $$todo; \
		while [ $$# -gt 0 ]; do \
			group=; size=0; \
			while [ $$# -gt 0 ] && [ $$size -lt $(TRAIN_JOBS) ]; do group="$$group $$1"; size=$$((size + 1)); shift; done; \
			threads=$$(( $(CORES) / size )); [ $$threads -ge 1 ] || threads=1; \
			pids=; \
			for v in $$group; do \
				dir=runs/$(PRESET)/$$sim/$$task/$$v; mkdir -p $$dir; \
				echo "$$sim $$task $$v: training on $$threads thread(s), log $$dir/train.out"; \
				$(PY) -m srg train --task $$task --sim $$sim --variant $$v --preset $(PRESET) --threads $$threads \
					$$(test -f $$dir/checkpoint.pt && echo --resume) > $$dir/train.out 2>&1 & pids="$$pids $$!"; \
			done; \
			for pid in $$pids; do wait $$pid || { echo "a training failed ($$sim $$task:$$group), see train.out"; kill $$pids 2>/dev/null; exit 1; }; done; \
			for v in $$group; do \
				echo "$$sim $$task $$v: sweeping"; \
				$(PY) -m srg eval --task $$task --sim $$sim --variant $$v --preset $(PRESET) > /dev/null || exit 1; \
			done; \
		done; \
		done; \
		$(PY) -m srg report --preset $(PRESET) --sim $$sim > /dev/null || exit 1; \
	done
	@for sim in $(SIMS); do echo "Table 1 ($$sim, preset $(PRESET)): results/$(PRESET)/$$sim/table1.md"; done

strips: $(STAMP)
	@for sim in mujoco pybullet; do \
		$(PY) -m srg exposure-strip --task pickbig --sim $$sim --preset $(PRESET) --out results/exposure_strips/pickbig_$$sim.png || exit 1; done

bench: $(STAMP)
	$(PY) -m srg bench sim --preset $(PRESET)
	$(PY) -m srg bench perception --preset $(PRESET)
	$(PY) -m srg bench policy --preset $(PRESET)
	$(PY) -m srg bench train --preset $(PRESET)
	$(PY) -m srg bench eval --preset $(PRESET)

clean-venv:
	rm -rf $(VENV)

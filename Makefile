# Two entry points, each doing all the set-up it needs on a fresh clone:
#   make book   build the book (HTML in _build/html), executing every chapter
#   make test   lint, docstring examples, unit tests and every chapter executed through nbval,
#               then the unit tests again on the newest Python (3.13 or 3.12), unpinned
# Both create .venv from environment/requirements.txt the first time (a stamp file skips
# the installation on later runs until the requirements or pyproject.toml change).

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.refrig-installed
NBVAL_DIR := .nbval

.PHONY: book test test-newest lint venv clean data data-properties data-baselines data-model data-variants data-scenarios \
	tuning-data tuning-data-13 tuning-validate data-beyond data-c1-rules data-peers noise-tuning \
	noise-tuning-kalman noise-tuning-adaptive-rmpc noise-tuning-ci noise-tuning-ci-staged noise-tuning-clean data-noise \
	data-noise-sensitivity data-final

venv: $(STAMP)

$(STAMP): environment/requirements.txt pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else \
		"the pins are for Python 3.11; run make PYTHON=/path/to/python3.11")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -r environment/requirements.txt
	$(BIN)/python -m pip install --no-deps -e .
	touch $@

# Sphinx re-reads only the pages whose source changed, and jupyter-book's execution cache keys a
# chapter on its cells only: a chapter that did not change keeps its outputs when the package or
# a stored study under data/ changed (after `make data-noise`, say), and would show the old
# numbers without re-checking them. Both are therefore dropped whenever the digest of refrig/
# and data/ differs from the last build's (the run cache, keyed on both, is kept).
INPUTS_DIGEST = _build/.inputs-digest
book: $(STAMP)
	@digest="$$(find refrig data -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 \
		| sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16)"; \
	if [ "$$(cat $(INPUTS_DIGEST) 2>/dev/null)" != "$$digest" ]; then \
		echo "refrig/ or data/ changed since the last build: executing every chapter"; \
		rm -rf _build/.doctrees _build/.jupyter_cache _build/jupyter_execute _build/html; fi; \
	$(BIN)/jupyter-book build . -W -n --keep-going && mkdir -p _build && \
		echo "$$digest" > $(INPUTS_DIGEST)

lint: $(STAMP)
	$(BIN)/ruff check refrig tests bench

# The chapters are MyST Markdown notebooks; nbval collects only .ipynb, so jupytext converts every
# chapter listed in _toc.yml into the git-ignored $(NBVAL_DIR)/ first. One pytest run then takes
# the docstring examples of refrig/ (--doctest-modules), the unit tests and the notebooks
# (--nbval-lax: a cell that raises fails the run). Meanwhile, .ci/unit_newest.sh runs the unit
# tests in a fresh virtual environment on the newest Python the machine has, with the
# dependencies unpinned (about 8 min): the two runs are single processes, one per core of a
# two-core machine, and its output is printed after pytest's. Lint, conversion
# and pytest all run even if an earlier one fails, so one run shows every failure; the exit code is
# non-zero if any failed (pytest's "no tests collected" is exit code 5, a failure too).
# A command started with & by a non-interactive shell ignores SIGINT, and a signal ignored on entry
# stays ignored in every process it starts (the shell cannot reset it): the tests of Ctrl-C would
# see no KeyboardInterrupt. This runs its arguments with SIGINT back at its default.
export DEFAULT_SIGINT := import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execvp(sys.argv[1], sys.argv[1:])

test: $(STAMP)
	@status=0; \
	echo "== ruff"; $(BIN)/ruff check refrig tests bench || status=1; \
	echo "== chapters -> $(NBVAL_DIR)/"; rm -rf $(NBVAL_DIR); \
	$(BIN)/python .ci/chapters_to_ipynb.py $(NBVAL_DIR) || status=1; \
	echo "== ruff on the chapters ($(NBVAL_DIR)/)"; $(BIN)/ruff check $(NBVAL_DIR) || status=1; \
	newest_log="$$(mktemp "$${TMPDIR:-/tmp}/refrig-newest-log.XXXXXX")"; \
	$(BIN)/python -c "$$DEFAULT_SIGINT" bash .ci/unit_newest.sh > "$$newest_log" 2>&1 & newest=$$!; \
	echo "== pytest (the unit tests on the newest Python run beside it)"; \
	$(BIN)/python -m pytest --doctest-modules refrig tests $(NBVAL_DIR) --nbval-lax \
		--nbval-cell-timeout=600 || status=1; \
	wait $$newest || status=1; \
	echo "== unit tests on the newest Python, unpinned (.ci/unit_newest.sh)"; \
	cat "$$newest_log"; rm -f "$$newest_log"; \
	if [ $$status -ne 0 ]; then echo "make test: FAILED (see above)" >&2; fi; \
	exit $$status

# The unit tests alone on the newest Python (3.13, else 3.12), unpinned; part of `make test`.
test-newest:
	bash .ci/unit_newest.sh

# The files of data/ that commands make, in dependency order (data/README.md lists every file of
# data/ with its kind, its command and what it depends on):
#   data-properties -> data-baselines -> data-model -> data-scenarios -> tuning-data (tuning-data-13) -> data-beyond
#   -> data-peers
# `make data` runs the generated ones (baselines, model, plant variants, scenarios; each study target runs it
# first), which take about two minutes and must give the committed files back byte for byte
# (check with `git status`). The stored studies are their own targets, hours of runs:
# tuning-data (about 80 min), data-beyond (hours) and data-peers (minutes; it needs the peer
# tools of `pip install -e .[bench]`).
data: data-properties data-baselines data-model data-variants data-scenarios

data-properties: $(STAMP)
	$(BIN)/refrig data properties

data-baselines: $(STAMP)
	$(BIN)/refrig data baselines

data-model: $(STAMP)
	$(BIN)/refrig data model --no-progress

data-variants: $(STAMP)
	$(BIN)/refrig data variants

data-scenarios: $(STAMP)
	$(BIN)/refrig data scenarios

data-beyond: data
	$(BIN)/refrig data beyond --workers 2

# C1 by the open-loop rule (the earlier C1) against C1 and C2 (the benchmark chapter), a few minutes.
data-c1-rules: data
	$(BIN)/refrig data c1-rules --workers 2

data-peers: data
	$(BIN)/python bench/peers.py --write

# The optimized-tuning study in data/results/tuning/, which the chapter "Optimized tuning" reads
# and re-checks: the Optuna search from scratch (400 trials, seed 0, 2 workers), then the paper's
# guideline procedure and the three parameter sets on the 50 validation scenarios, then the same
# with four training scenarios. About 25 min on two shared cores with the DAQP QP path. Re-run it
# when the chapter reports that the stored J no longer reproduces (a change of the plant, the
# controller or its solver).
# The second study adds the training scenarios seed-2001..2004.toml of
# data/generated/scenarios/training (random scenarios under the margin rule, `make
# data-scenarios`) to pid2018 in the objective.
TUNING := data/results/tuning
# the chosen sets on the 50 validation scenarios beside the paper's and the guideline's
VALIDATE := $(BIN)/refrig tune-validate --guideline $(TUNING)/guideline_best.toml --workers 2
# ... all of them, the guideline procedure afresh, and rmpc-sci's candidate settings (the
# recipe of tuning-validate, also the last step of tuning-data-13)
define VALIDATE_ALL
rm -f $(TUNING)/guideline_best.toml
$(VALIDATE) --tuned $(TUNING)/rmpc_pid2018_best.toml --out $(TUNING)/validation_pid2018.csv
$(VALIDATE) --tuned $(TUNING)/rmpc_train_best.toml --out $(TUNING)/validation_train.csv
$(VALIDATE) --tuned $(TUNING)/rmpc_balanced_best.toml --out $(TUNING)/validation_balanced.csv
$(VALIDATE) --tuned $(TUNING)/rmpc_guarded_best.toml --out $(TUNING)/validation_guarded.csv
$(VALIDATE) --tuned $(TUNING)/rmpc-moves_best.toml --out $(TUNING)/validation_moves.csv
$(VALIDATE) --tuned $(TUNING)/rmpc_best.toml --out $(TUNING)/validation.csv
$(VALIDATE) --tuned $(TUNING)/rmpc-sci_best.toml --out $(TUNING)/validation_sci.csv
$(BIN)/refrig data beyond --sci-candidates --workers 2
endef
TRAINING := data/generated/scenarios/training
TRAINING_SEEDS := 2001 2002 2003 2004
tuning-data: data
	rm -f $(TUNING)/rmpc_pid2018_study.journal $(TUNING)/rmpc_train_study.journal
	$(BIN)/refrig tune --controller rmpc --trials 400 --workers 2 --seed 0 \
		--storage $(TUNING)/rmpc_pid2018_study.journal --out $(TUNING)/rmpc_pid2018_best.toml \
		--trials-csv $(TUNING)/rmpc_pid2018_trials.csv
	$(BIN)/refrig tune --controller rmpc --trials 120 --workers 2 --seed 0 --scenario pid2018 \
		$(foreach s,$(TRAINING_SEEDS),--scenario $(TRAINING)/seed-$(s).toml) \
		--storage $(TUNING)/rmpc_train_study.journal --out $(TUNING)/rmpc_train_best.toml \
		--trials-csv $(TUNING)/rmpc_train_trials.csv
	$(MAKE) tuning-data-13

# The searches on pid2018 and the twelve training scenarios seed-2001..2012: rmpc with the
# balanced aggregate (max of J on pid2018 and the mean J on the others) and with the guarded one
# (max of J on pid2018 and the others' median / 1.25), rmpc with the move weights (balanced),
# rmpc with the move weights (guarded, 480 trials: the tuned rmpc, rmpc_best.toml),
# and rmpc-sci (its space adds the settled condition and the move weights) with the worst J over
# the thirteen; the pid2018-only trials with J <= 0.758 run on the twelve (tune-front); then
# tuning-validate (every chosen set on the validation scenarios, the guideline procedure, the
# comparison of rmpc-sci's candidate default settings). About 55 min on two quiet cores.
TRAINING_SEEDS_13 := $(shell seq 2001 2012)
TRAINING_13 := --scenario pid2018 $(foreach s,$(TRAINING_SEEDS_13),--scenario $(TRAINING)/seed-$(s).toml)
tuning-data-13: $(STAMP)
	rm -f $(TUNING)/rmpc_balanced_study.journal $(TUNING)/rmpc_guarded_study.journal \
		$(TUNING)/rmpc-moves_study.journal $(TUNING)/rmpc_study.journal \
		$(TUNING)/rmpc-sci_study.journal
	$(BIN)/refrig tune --controller rmpc --aggregate balanced --trials 160 --workers 2 --seed 0 \
		$(TRAINING_13) --storage $(TUNING)/rmpc_balanced_study.journal \
		--out $(TUNING)/rmpc_balanced_best.toml --trials-csv $(TUNING)/rmpc_balanced_trials.csv
	$(BIN)/refrig tune --controller rmpc --aggregate guarded --trials 160 --workers 2 --seed 0 \
		$(TRAINING_13) --storage $(TUNING)/rmpc_guarded_study.journal \
		--out $(TUNING)/rmpc_guarded_best.toml --trials-csv $(TUNING)/rmpc_guarded_trials.csv
	$(BIN)/refrig tune --controller rmpc --space rmpc-moves --aggregate balanced --trials 160 \
		--workers 2 --seed 0 $(TRAINING_13) --storage $(TUNING)/rmpc-moves_study.journal \
		--out $(TUNING)/rmpc-moves_best.toml --trials-csv $(TUNING)/rmpc-moves_trials.csv
	$(BIN)/refrig tune --controller rmpc --space rmpc-moves --aggregate guarded --trials 480 \
		--workers 2 --seed 0 $(TRAINING_13) --storage $(TUNING)/rmpc_study.journal \
		--out $(TUNING)/rmpc_best.toml --trials-csv $(TUNING)/rmpc_trials.csv
	$(BIN)/refrig tune-front --trials-csv $(TUNING)/rmpc_pid2018_trials.csv --max-J 0.758 \
		$(foreach s,$(TRAINING_SEEDS_13),--scenario $(TRAINING)/seed-$(s).toml) \
		--workers 2 --out $(TUNING)/pid2018_front.csv
	$(BIN)/refrig tune --controller rmpc-sci --aggregate worst --trials 200 --workers 2 --seed 0 \
		$(TRAINING_13) --storage $(TUNING)/rmpc-sci_study.journal \
		--out $(TUNING)/rmpc-sci_best.toml --trials-csv $(TUNING)/rmpc-sci_trials.csv
	$(VALIDATE_ALL)

# The stored searches record J against C2 only, the baseline they minimize against; what
# depends on C1 is measured on the chosen sets. After C1 is re-frozen, this re-runs those
# (minutes): the guideline procedure, every tune-validate table and rmpc-sci's candidate settings.
tuning-validate: data
	$(VALIDATE_ALL)

# The noise-and-mismatch study (data/results/noise/), which the chapter "Noise and model
# mismatch" reads and re-checks. noise-tuning: the search of ofmpc-adaptive on the training set of
# refrig.benchmark.uncertainty (training scenarios 2001-2004, each clean, under the sensor noise
# at seeds 5001 and 5002, and on the plant variants 101 and 102), then the choice among its five
# best trials on the selection set (refrig tune-select); about 30 min. data-noise: every
# controller on the test set (about an hour, the nonlinear MPC most of it).
NOISE := data/results/noise
PLANTS := data/generated/plants
noise-tuning: data
	rm -f $(NOISE)/ofmpc-adaptive_study.journal
	$(BIN)/refrig tune --controller ofmpc-adaptive --space ofmpc-adaptive --trials 100 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --noise sensor --noise-seeds 5001,5002 --plant-params $(PLANTS)/variant-0101.toml --plant-params $(PLANTS)/variant-0102.toml --storage $(NOISE)/ofmpc-adaptive_study.journal --out $(NOISE)/ofmpc-adaptive_search.toml --trials-csv $(NOISE)/ofmpc-adaptive_trials.csv
	$(BIN)/refrig tune-select --controller ofmpc-adaptive --space ofmpc-adaptive --trials-csv $(NOISE)/ofmpc-adaptive_trials.csv --top 5 --workers 2 --table $(NOISE)/ofmpc-adaptive_selection.csv --out $(NOISE)/ofmpc-adaptive_best.toml

# The rmpc family's design for noise (rmpc-sci-kalman: rmpc-sci with a Kalman filter and a
# filtered condition) searched as ofmpc-adaptive is, on the same training set, and its five best
# compared on the selection set; about 25 min. Twice ofmpc-adaptive's trials: its space has 13
# dimensions to ofmpc-adaptive's 8, and a first search of 100 found its best at the last trial.
noise-tuning-kalman: data
	rm -f $(NOISE)/rmpc-sci-kalman_study.journal
	$(BIN)/refrig tune --controller rmpc-sci-kalman --space rmpc-sci-kalman --trials 200 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --noise sensor --noise-seeds 5001,5002 --plant-params $(PLANTS)/variant-0101.toml --plant-params $(PLANTS)/variant-0102.toml --storage $(NOISE)/rmpc-sci-kalman_study.journal --out $(NOISE)/rmpc-sci-kalman_search.toml --trials-csv $(NOISE)/rmpc-sci-kalman_trials.csv
	$(BIN)/refrig tune-select --controller rmpc-sci-kalman --space rmpc-sci-kalman --trials-csv $(NOISE)/rmpc-sci-kalman_trials.csv --top 5 --workers 2 --table $(NOISE)/rmpc-sci-kalman_selection.csv --out $(NOISE)/rmpc-sci-kalman_best.toml

# The same search of the rmpc family with the adaptive filter of ofmpc-adaptive
# (rmpc-sci-adaptive: rmpc-sci-kalman whose filter follows the noise it measures, its floor
# searched as ofmpc-adaptive's); 200 trials as rmpc-sci-kalman's, its space having one more
# dimension; about 35 min.
noise-tuning-adaptive-rmpc: data
	rm -f $(NOISE)/rmpc-sci-adaptive_study.journal
	$(BIN)/refrig tune --controller rmpc-sci-adaptive --space rmpc-sci-adaptive --trials 200 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --noise sensor --noise-seeds 5001,5002 --plant-params $(PLANTS)/variant-0101.toml --plant-params $(PLANTS)/variant-0102.toml --storage $(NOISE)/rmpc-sci-adaptive_study.journal --out $(NOISE)/rmpc-sci-adaptive_search.toml --trials-csv $(NOISE)/rmpc-sci-adaptive_trials.csv
	$(BIN)/refrig tune-select --controller rmpc-sci-adaptive --space rmpc-sci-adaptive --trials-csv $(NOISE)/rmpc-sci-adaptive_trials.csv --top 5 --workers 2 --table $(NOISE)/rmpc-sci-adaptive_selection.csv --out $(NOISE)/rmpc-sci-adaptive_best.toml

# ofmpc-adaptive with the paper's conditional integral on its reference (ofmpc-adaptive-ci), its
# gains, thresholds and the condition's filter searched with ofmpc-adaptive's quantities, on the
# same training set, sampler, seed and batches, and its five best compared on the selection set.
# 200 trials, as the rmpc designs, whose spaces have as many dimensions (13); about 55 min.
noise-tuning-ci: data
	rm -f $(NOISE)/ofmpc-adaptive-ci_study.journal
	$(BIN)/refrig tune --controller ofmpc-adaptive-ci --space ofmpc-adaptive-ci --trials 200 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --noise sensor --noise-seeds 5001,5002 --plant-params $(PLANTS)/variant-0101.toml --plant-params $(PLANTS)/variant-0102.toml --storage $(NOISE)/ofmpc-adaptive-ci_study.journal --out $(NOISE)/ofmpc-adaptive-ci_search.toml --trials-csv $(NOISE)/ofmpc-adaptive-ci_trials.csv
	$(BIN)/refrig tune-select --controller ofmpc-adaptive-ci --space ofmpc-adaptive-ci --trials-csv $(NOISE)/ofmpc-adaptive-ci_trials.csv --top 5 --workers 2 --table $(NOISE)/ofmpc-adaptive-ci_selection.csv --out $(NOISE)/ofmpc-adaptive-ci_best.toml

# The integral of ofmpc-adaptive-ci on the superheat alone (its gain, threshold and the
# condition's filter, three quantities; the temperature's gain went to the lower end of its range
# in the 13-dimensional search) searched on top of the chosen ofmpc-adaptive, whose eight stay
# fixed. Same training set, sampler, seed and batches; 60 trials, 20 per quantity as
# ofmpc-adaptive's search had about 12; its five best on the selection set (about 20 min).
noise-tuning-ci-staged: data
	rm -f $(NOISE)/ofmpc-adaptive-ci-superheat_study.journal
	$(BIN)/refrig tune --controller ofmpc-adaptive-ci --space ofmpc-adaptive-ci-superheat --params $(NOISE)/ofmpc-adaptive_best.toml --trials 60 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --noise sensor --noise-seeds 5001,5002 --plant-params $(PLANTS)/variant-0101.toml --plant-params $(PLANTS)/variant-0102.toml --storage $(NOISE)/ofmpc-adaptive-ci-superheat_study.journal --out $(NOISE)/ofmpc-adaptive-ci-superheat_search.toml --trials-csv $(NOISE)/ofmpc-adaptive-ci-superheat_trials.csv
	$(BIN)/refrig tune-select --controller ofmpc-adaptive-ci --space ofmpc-adaptive-ci-superheat --params $(NOISE)/ofmpc-adaptive_best.toml --trials-csv $(NOISE)/ofmpc-adaptive-ci-superheat_trials.csv --top 5 --workers 2 --table $(NOISE)/ofmpc-adaptive-ci-superheat_selection.csv --out $(NOISE)/ofmpc-adaptive-ci-superheat_best.toml

# Does designing for noise cost clean J? The same search of ofmpc-adaptive (space, budget, seed,
# batches, training schedules) on the training schedules clean alone, no noise and no variant;
# the chapter runs its best trial beside the chosen design (about 4 min).
noise-tuning-clean: data
	rm -f $(NOISE)/ofmpc-adaptive-clean_study.journal
	$(BIN)/refrig tune --controller ofmpc-adaptive --space ofmpc-adaptive --trials 100 --workers 2 --seed 0 --scenario $(TRAINING)/seed-2001.toml --scenario $(TRAINING)/seed-2002.toml --scenario $(TRAINING)/seed-2003.toml --scenario $(TRAINING)/seed-2004.toml --storage $(NOISE)/ofmpc-adaptive-clean_study.journal --out $(NOISE)/ofmpc-adaptive-clean_search.toml --trials-csv $(NOISE)/ofmpc-adaptive-clean_trials.csv

data-noise: data
	$(BIN)/refrig data noise --workers 2

# The chosen ofmpc-adaptive parameters moved one at a time on the training set (eight minutes):
# after every new choice of them (make noise-tuning), since the chapter checks it is theirs.
data-noise-sensitivity: data
	$(BIN)/refrig data noise-sensitivity --workers 2

# The final test of the closing chapter: the headline controllers on the 50 final test
# scenarios (seeds 3001-3050, which no search or selection uses), clean and under the sensor
# noise, run once after every search and selection (about ten minutes).
data-final: data
	$(BIN)/refrig data final --workers 2

clean:
	rm -rf _build $(NBVAL_DIR) .pytest_cache .ruff_cache

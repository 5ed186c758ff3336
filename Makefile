# make demo | make test | make bench | make experiments -- each creates .venv when missing.
VENV   := .venv
PY     := $(VENV)/bin/python
PYTEST := $(VENV)/bin/pytest
SOURCES := $(shell find smc_ros sim msg_bridge scripts config launch -type f \
             -not -name '*.pyc' -not -path '*/__pycache__/*' 2>/dev/null) \
           pyproject.toml setup.py setup.cfg package.xml resource/smc_ros

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all demo test test-baselines bench faults experiments experiments-appearance \
	experiments-ch7-close experiments-ch7-colour experiments-baselines venv clean

all: test

# Third-party dependencies: reinstalled only when pyproject.toml changes.
$(VENV)/.deps: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip 'setuptools>=70.1' wheel
	$(PY) -m pip install -q --no-build-isolation '.[dev]'
	touch $@

# The package itself (non-editable: pip installs the data files ros2 run needs).
# The C extensions are also built in place, so 'python -m smc_ros.nodes...' run from the
# repository root (where the source tree shadows the installed package) finds them.
$(VENV)/.installed: $(VENV)/.deps $(SOURCES)
	$(PY) -m pip install -q --no-deps --no-build-isolation --force-reinstall .
	$(PY) setup.py -q build_ext --inplace 2>/dev/null
	rm -rf build
	touch $@

venv: $(VENV)/.installed

# learn on the fast path (study 1, one seed: 20 runs), then act on that model live through
# the ROS nodes: the robot finds the marker and breaks the beam (docs/demo.md)
demo: $(VENV)/.installed
	$(VENV)/bin/smc-ros experiment ch4-study1 --seeds 1 --out runs/study1-seed0
	$(VENV)/bin/smc-ros demo --duration 90 --real-time-factor 3 --seed 77 --camera-rate 10 --out runs \
	    --model runs/study1-seed0/models/study1-seed0.sqlite

test: $(VENV)/.installed
	$(PYTEST) -q

# The deep baseline's extra (torch CPU build from this machine's disk, stable-baselines3,
# gymnasium) and its tests; not in 'make test', which stays free of a 200 MB download.
test-baselines: $(VENV)/.installed
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q --no-build-isolation '.[baselines]'
	$(PYTEST) -q tests/studies/test_deep_baseline.py

bench: $(VENV)/.installed
	$(PY) bench/run.py

# The long fault suite (tests/faults/): SIGKILL storms, 30 stall trials, 10,000 random
# messages per input topic, a one-hour simulated soak; prints what it measured (~15 min).
faults: $(VENV)/.installed
	$(PYTEST) -q -s -m faults tests/faults

# The three Ch.4 studies as the issue measures them: 10 seeds, 20 runs, 120 s (~1.5 h on
# 2 cores). Results in results/<study>/ (runs.csv, summary.json, plots).
experiments: $(VENV)/.installed
	$(VENV)/bin/smc-ros experiment ch4-study1 --seeds 10 --out results/study1
	$(VENV)/bin/smc-ros experiment ch4-study2 --seeds 10 --out results/study2
	$(VENV)/bin/smc-ros experiment ch4-study3 --seeds 10 --out results/study3
	$(VENV)/bin/smc-ros experiment ch5-distributed --seeds 10 --out results/ch5-distributed
	$(VENV)/bin/smc-ros experiment ch5-bootstrap --seeds 10 --out results/ch5-bootstrap \
	    --pretrained results/ch5-distributed

# The model-free baselines against the SMDP in robot time: Q(lambda)'s own sweep (its best
# setting is study 1's qlambda), then study 1 for 200 runs, SMDP and Q(lambda), whose
# summary.json has sample_efficiency and sample_efficiency.png the curves (~1 h, 2 cores).
experiments-baselines: $(VENV)/.installed
	$(VENV)/bin/smc-ros experiment ch4-qsweep --seeds 2 --out results/ch4-qsweep
	$(VENV)/bin/smc-ros experiment ch4-study1 --seeds 3 --runs 200 --policies smdp,qlambda \
	    --out results/study1-200

# The Ch.6/7 vocabulary, trained on views no run uses: made once, kept between targets.
results/vocabulary.npz: | $(VENV)/.installed
	mkdir -p results
	$(VENV)/bin/smc-ros train-vocabulary --out $@ --images 150 --words 500

# Ch.6 and Ch.7 in the natural arena (one vocabulary for all, trained on views no run
# uses): the Table 6.1 sweep, the appearance study, the POSMDP study, and five bags with
# ground truth scored by every estimator (~4 h on 2 cores).
experiments-appearance: $(VENV)/.installed results/vocabulary.npz
	$(VENV)/bin/smc-ros experiment ch6-sweep --seeds 1 --runs 10 --out results/ch6-sweep \
	    --vocabulary results/vocabulary.npz
	$(VENV)/bin/smc-ros experiment ch6-appearance --seeds 10 --out results/ch6-appearance \
	    --vocabulary results/vocabulary.npz
	$(VENV)/bin/smc-ros experiment ch7-posmdp --seeds 10 --out results/ch7-posmdp \
	    --vocabulary results/vocabulary.npz
	for s in 101 102 103 104 105 $$(seq 201 220); do test -d results/ch7-bags/bag$$s || \
	    $(VENV)/bin/smc-ros posmdp record --out results/ch7-bags/bag$$s --seed $$s \
	    --duration 300 --vocabulary results/vocabulary.npz; done
	$(VENV)/bin/smc-ros posmdp evaluate results/ch7-bags/bag10[1-5] \
	    --vocabulary results/vocabulary.npz --out results/ch7-eval
	$(VENV)/bin/smc-ros posmdp evaluate results/ch7-bags/bag2[0-2][0-9] \
	    --vocabulary results/vocabulary.npz --out results/ch7-eval-20

# Ch.7 online from the close start (the marker 0.45-0.75 m ahead, 60 s runs): the POSMDP
# learner, random on its states and held_random (random the states cannot pace), and the
# control on the simulator's view label (label_smdp, label_random; docs/studies.md, "Ch.7:
# the proposed online figure on held-out seeds", "Ch.7: goal evidence"); ~2 h 15 min on 2 cores.
experiments-ch7-close: $(VENV)/.installed results/vocabulary.npz
	$(VENV)/bin/smc-ros experiment ch7-posmdp --seeds 10 --start marker_ahead \
	    --start-distance 0.45,0.75 --time-limit 60 \
	    --policies smdp,random,held_random,label_smdp,label_random \
	    --vocabulary results/vocabulary.npz --out results/ch7-close

# The same start with the Ch.7 learner of config/posmdp.yaml (the goal placed by its
# colours) against random on its states: the README's online Ch.7 figure (~25 min on 2 cores).
experiments-ch7-colour: $(VENV)/.installed results/vocabulary.npz
	$(VENV)/bin/smc-ros experiment ch7-posmdp --seeds 10 --start marker_ahead \
	    --start-distance 0.45,0.75 --time-limit 60 --policies smdp,random \
	    --params-file config/posmdp.yaml \
	    --vocabulary results/vocabulary.npz --out results/ch7-colour

clean:
	rm -rf $(VENV) build *.egg-info

# Two commands on a fresh machine: `make demo` and `make test`.
# The first target that needs the virtualenv creates it and installs the pinned dependencies
# and the nine packages (editable); later runs reuse it unless a requirement file changed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PKGS   := lower_body_msgs_py lower_body_description lower_body_control lower_body_runtime joint_slave lower_body_sim lower_body_master lower_body_bringup lower_body_tools
# Every C extension's source and header too: a changed one is rebuilt by the next make.
PKG_FILES := $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml) \
	$(wildcard $(foreach p,$(PKGS),src/$(p)/$(p)/*.c src/$(p)/$(p)/*.h))
RUNS   ?= runs

SHELL := bash
.SHELLFLAGS := -eo pipefail -c
# pip prints one warning per package for this machine's missing local indexes: hide them.
QUIET_PIP := 2>&1 | { grep -v 'is ignored: it is neither' || true; }

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: install test demo demo-paper-start demo-walk demo-push demo-push-free demo-walk-fixed demo-turn demo-turn-fixed \
	analysis bench bench-quick lint live \
	docker-build docker-up clean

$(STAMP): requirements.txt constraints.txt $(PKG_FILES)
	@# The ROS 2 Jazzy wheels on PyPI are built for CPython 3.11 only: say so, not pip.
	@test -x $(BIN)/python || $(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' \
		|| { echo "make: $(PYTHON) is Python $$($(PYTHON) -c 'import platform; print(platform.python_version())'); the ROS wheels need 3.11: make PYTHON=python3.11 ..." >&2; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -c constraints.txt -r requirements.txt $(QUIET_PIP)
	@# Each package's console scripts are made anew (a package that no longer has one leaves none).
	rm -rf $(foreach p,$(PKGS),$(VENV)/lib/$(p))
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
		$(foreach p,$(PKGS),-e src/$(p)) $(QUIET_PIP)
	@# setup.cfg puts console scripts in lib/<pkg>/ (the ament layout `ros2 run` expects);
	@# link them into the venv's bin/ too, so an activated venv finds them on PATH.
	find $(BIN) -xtype l -delete
	for f in $(VENV)/lib/*/*; do case "$$f" in */python3*) ;; *) [ -f "$$f" ] && [ -x "$$f" ] && ln -sf "$$(realpath $$f)" $(BIN)/; esac; done; true
	touch $@

install: $(STAMP)

# Each test file runs whole on one of as many worker processes as cores (at most 4): the
# stacks under test spend much of their time waiting (lockstep, discovery), which another
# worker's tests fill. The files with real-time tests run together on one worker, first,
# while another runs the pure tests that may run beside them (conftest.py).
# Each worker has a ROS domain of its own (conftest.py). One file: .venv/bin/python -m pytest F.
test: $(STAMP)
	$(BIN)/python -m pytest --numprocesses=auto --maxprocesses=4 --dist=loadgroup \
		--no-loadscope-reorder

demo: $(STAMP)
	$(BIN)/lower_body_demo --out $(RUNS)

demo-paper-start: $(STAMP)
	$(BIN)/lower_body_demo --out $(RUNS) --paper-start

# The walk on the ground (docs/walking.md), ppd and ctc: W1 (the planarizer, ten slaves),
# then W2 (the ankle_roll robot free in 3-D, twelve slaves).
demo-walk: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_ground_walk --out $(RUNS)
	$(BIN)/python -m lower_body_bringup.demo_ground_walk --out $(RUNS) --config w2

# Pushes on the pelvis mid-walk (docs/walking.md): the largest survived, ppd and ctc.
demo-push: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_push --out $(RUNS)

# The same on the free 3-D walk (W2): forward and lateral pushes, each swept to its limit.
demo-push-free: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_push --out $(RUNS) --config w2

# The sudden turn on the ground: W2, the heading turned by the hip yaws, the walk going on.
demo-turn: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_ground_walk --out $(RUNS) --config w2-turn

# The CPG gait with the pelvis bolted in the air (no ground), and its sudden turn.
demo-walk-fixed: $(STAMP)
	$(BIN)/lower_body_demo --out $(RUNS) --task walk

demo-turn-fixed: $(STAMP)
	$(BIN)/lower_body_demo --out $(RUNS) --task turn

# Flexible joints (docs/flexible-links.md): the resonance bound and the gear ratio, tested.
.PHONY: demo-resonance demo-gear-ratio
demo-resonance: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_resonance --out $(RUNS)

demo-gear-ratio: $(STAMP)
	$(BIN)/python -m lower_body_bringup.demo_gear_ratio --out $(RUNS)

analysis: $(STAMP)
	$(BIN)/lower_body_analysis --out $(RUNS)/analysis

bench: $(STAMP)
	$(BIN)/python -m lower_body_tools.bench --out $(RUNS)/bench

live: $(STAMP)
	$(BIN)/lower_body_launch --tf --foxglove --keep-running

docker-build:
	docker build -f docker/Dockerfile -t lower-body:latest .

docker-up:
	docker compose -f docker/compose.yaml up --build

bench-quick: $(STAMP)
	$(BIN)/python -m lower_body_tools.bench --quick --out $(RUNS)/bench-quick

lint: $(STAMP)
	$(BIN)/ruff check src test

clean:
	rm -rf $(VENV) build install log

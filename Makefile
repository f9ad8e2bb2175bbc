# dmpctl — a fresh machine needs only Python >= 3.11 and make: `make demo` and `make test` install the rest.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO := build/demo
# offscreen rendering of the MuJoCo scene (EGL through Mesa's software renderer)
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1

.PHONY: install system-deps browser demo demo-square study study-defaults study-clearance study-square demo-fixtures test test-fast docs lint format bench fixtures clean

install: $(STAMP)

$(STAMP): pyproject.toml Makefile
	$(MAKE) system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# ur: ur_rtde 1.6.5, so the tests run the real client against the controller emulator (optional for users);
	# ray: so the tests run dmpctl sweep --backend ray (optional for users); docs: so make test builds the site
	$(BIN)/python -m pip install -q -e '.[test,bench,ur,ray,docs]'
	touch $(STAMP)

# apt only when a package is missing (and only where apt exists: elsewhere rendering reports it is unavailable)
system-deps:
	@if command -v dpkg >/dev/null && ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
		echo "installing $(APT_PACKAGES)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $(APT_PACKAGES); \
	fi

# the report tests load report.html in Debian's headless Chromium (apt only when it is missing)
browser:
	@if ! command -v chromium >/dev/null && command -v apt-get >/dev/null; then \
		echo "installing chromium (for the report.html tests)"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium; \
	fi

lint: install
	$(BIN)/ruff check dmpctl tests bench fixtures
	$(BIN)/ruff format --check dmpctl tests bench fixtures

format: install
	$(BIN)/ruff format dmpctl tests bench fixtures
	$(BIN)/ruff check --fix dmpctl tests bench fixtures

# the documentation site (docs/, mkdocs.yml) into build/site; --strict: a broken link or a missing page fails
docs: install
	$(BIN)/mkdocs build --strict --quiet

# The suite but the real-time UR emulator tests on up to 4 cores (pytest-xdist), then those alone, on a machine
# no other test loads (their 500 Hz loop misses deadlines under load). Bytecode caching on whatever the shell
# says (PYTHONDONTWRITEBYTECODE): the suite starts Python processes by the hundred (workers, pools, commands),
# and without the cache every one of them compiles dmpctl's sources again (collection alone 9.4 s -> 4.5 s).
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest
PARALLEL := -n auto --maxprocesses 4
test: install lint browser docs
	$(PYTEST) -m "not realtime" $(PARALLEL)
	$(PYTEST) -m realtime

# everything but the tests that run the UR controller emulator in real time (marker `realtime`)
test-fast: install lint docs
	$(PYTEST) -m "not realtime" $(PARALLEL)

bench: install
	$(BIN)/python bench/run.py

fixtures: install
	$(BIN)/python fixtures/make_fixtures.py
	$(BIN)/python fixtures/make_bags.py
	$(BIN)/python fixtures/make_dmp_fixtures.py

# The thesis experiment in simulation, end to end: teach, learn, generalise to 40 holes, insert, evaluate.
# The same table on every x86-64 Linux machine (with the same package versions): one thread per process, and
# the CPU-dependent code paths that change the last bits of floating-point results pinned to ones every
# x86-64-v2 CPU has — numpy's SIMD dispatch, OpenBLAS's kernel, glibc's AVX2/FMA variants of libm. Measured
# spread without this: docs/design/results.md, "Is make demo the same everywhere?".
demo: export OMP_NUM_THREADS = 1
demo: export OPENBLAS_NUM_THREADS = 1
demo: export MKL_NUM_THREADS = 1
demo: export OPENBLAS_CORETYPE = Nehalem
demo: export NPY_DISABLE_CPU_FEATURES = X86_V3 X86_V4 AVX512_ICL AVX512_SPR
demo: export GLIBC_TUNABLES = glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F,-AVX2_Usable,-FMA_Usable,-AVX512F_Usable
demo: install
	rm -rf $(DEMO)
	$(BIN)/dmpctl record --sim --demos 6 --seed 1 --out $(DEMO)/bags
	$(BIN)/dmpctl convert $(DEMO)/bags/demo_* --out $(DEMO)/task
	$(BIN)/dmpctl fit $(DEMO)/task/*.csv --out $(DEMO)/model.json
	$(BIN)/dmpctl generate $(DEMO)/model.json --out $(DEMO)/holes
	$(BIN)/dmpctl execute $(DEMO)/holes --driver sim --strategy positional,hybrid,search --out $(DEMO)/runs
	$(BIN)/dmpctl evaluate $(DEMO)/runs --out $(DEMO)/report

# The studies behind the defaults (BENCHMARKS.md, "Defaults decided by study"; the README's headline table):
# robots 0-9 x teachers 1, 11, 800 holes per alternative; the hybrid variants and the search reuse the task
# chain's learned cells. Six sweeps of 10-30 min each on 2 cores; each sweep can be resumed (dmpctl sweep --out DIR --resume).
DEFAULTS := build/study-defaults
SWEEP_DEFAULTS := $(BIN)/dmpctl sweep --robots 0-9 --workers 2 --no-report
study-defaults: install
	rm -rf $(DEFAULTS)
	$(SWEEP_DEFAULTS) --teachers 1,11 --strategy positional,hybrid --space joint --press add --friction 0 --out $(DEFAULTS)/joint
	$(SWEEP_DEFAULTS) --teachers 1,11 --strategy positional,hybrid --space task --press add --friction 0 --out $(DEFAULTS)/task
	for v in "max03:--press max --friction 0.3" "max:--press max --friction 0" "zero:--press max --friction 0.3 --force-reference zero"; do \
		name=$${v%%:*}; mkdir -p $(DEFAULTS)/$$name && cp -al $(DEFAULTS)/task/cells $(DEFAULTS)/$$name/cells && \
		$(SWEEP_DEFAULTS) --teachers 1,11 --strategy hybrid --space task $${v#*:} --out $(DEFAULTS)/$$name || exit 1; \
	done
	mkdir -p $(DEFAULTS)/search && cp -al $(DEFAULTS)/task/cells $(DEFAULTS)/search/cells
	$(SWEEP_DEFAULTS) --teachers 11 --strategy search --space task --out $(DEFAULTS)/search
	$(BIN)/dmpctl compare $(DEFAULTS)/joint $(DEFAULTS)/task --strategy positional
	$(BIN)/dmpctl compare $(DEFAULTS)/joint $(DEFAULTS)/task --strategy hybrid
	$(BIN)/dmpctl compare $(DEFAULTS)/task $(DEFAULTS)/max03 --strategy hybrid
	$(BIN)/dmpctl compare $(DEFAULTS)/max $(DEFAULTS)/max03 --strategy hybrid
	$(BIN)/dmpctl compare $(DEFAULTS)/max03 $(DEFAULTS)/zero --strategy hybrid
	$(BIN)/dmpctl compare $(DEFAULTS)/task $(DEFAULTS)/max03 --strategy positional --strategy-b hybrid

# The thesis's future work (issue 20, docs/howto/studies.md): success against the hole's clearance (1.8 / 0.6 /
# 0.2 / 0.1 mm diametral) and tilt (upright, and holes tilted up to 10 deg that the plans know), robots 0-9 x 10 holes
# x positional, hybrid, search; then a cell tilted 3 deg more than the plans know at 0.2 mm, search without and
# with orientation admittance (and phase stopping). About an hour on 2 cores; the table, figure and page:
# bench/study_clearance.py.
CLEARANCE := build/study-clearance
SWEEP_CLEARANCE := $(BIN)/dmpctl sweep --robots 0-9 --teachers 1 --per-circle 2 --workers 2
study-clearance: install
	rm -rf $(CLEARANCE)
	for t in 0 10; do first=; for d in 12 10.8 10.4 10.3; do out=$(CLEARANCE)/tilt$$t/d$$d; \
		if [ -n "$$first" ]; then mkdir -p $$out && cp -al $$first/cells $$out/cells; fi; \
		$(SWEEP_CLEARANCE) --tilt-spread $$t --hole-diameter $$d --strategy positional,hybrid,search --out $$out \
			|| exit 1; [ -n "$$first" ] || first=$$out; done; done
	for r in "search:3:search:" "search_rotational:3:search:--rotational" \
		"search_rotational_phasestop:3:search:--rotational --phase-stop" "search_t1.5:1.5:search:" \
		"search_rotational_phasestop_t1.5:1.5:search:--rotational --phase-stop" "positional_hybrid:3:positional,hybrid:" \
		"hybrid_rotational_phasestop:3:hybrid:--rotational --phase-stop" "align:3:align:"; do \
		name=$${r%%:*}; rest=$${r#*:}; tilt=$${rest%%:*}; rest=$${rest#*:}; out=$(CLEARANCE)/misaligned/$$name; \
		mkdir -p $$out && cp -al $(CLEARANCE)/tilt0/d12/cells $$out/cells && $(SWEEP_CLEARANCE) --hole-diameter 10.4 \
			--hole-tilt $$tilt --tilt-azimuth 30 --strategy $${rest%%:*} $${rest#*:} --out $$out || exit 1; done
	$(BIN)/dmpctl compare $(CLEARANCE)/misaligned/search $(CLEARANCE)/misaligned/search_rotational --strategy search
	$(BIN)/dmpctl compare $(CLEARANCE)/misaligned/search_rotational $(CLEARANCE)/misaligned/search_rotational_phasestop \
		--strategy search
	$(BIN)/python bench/study_clearance.py $(CLEARANCE)

# A study (docs/howto/studies.md): 3 simulated robots x 2 teachers x the thesis grid x three strategies, 720 episodes.
study: install
	rm -rf build/study
	$(BIN)/dmpctl sweep --robots 0-2 --teachers 1-2 --strategy positional,hybrid,search --out build/study --workers 2

# The square peg on ten simulated robots (docs/howto/square-peg.md): 1200 episodes, ~25 min on 2 cores.
study-square: install
	rm -rf build/study-square
	$(BIN)/dmpctl sweep --robots 0-9 --teachers 1 --peg square --yaw-spread 15 --strategy positional,hybrid,align --out build/study-square --workers 2

# The DMP lecture's square peg (10 mm in a 10.8 mm hole) at holes turned by up to ±15°: the trajectories turned
# with each hole (positional, hybrid, search, align), then the ablation that leaves the whole turn to align.
SQUARE := build/demo-square
demo-square: install
	rm -rf $(SQUARE)
	$(BIN)/dmpctl record --sim --peg square --demos 6 --seed 1 --out $(SQUARE)/bags
	$(BIN)/dmpctl convert $(SQUARE)/bags/demo_* --out $(SQUARE)/task
	$(BIN)/dmpctl fit $(SQUARE)/task/*.csv --out $(SQUARE)/model.json
	$(BIN)/dmpctl generate $(SQUARE)/model.json --out $(SQUARE)/holes --yaw-spread 15 --seed 0
	$(BIN)/dmpctl execute $(SQUARE)/holes --driver sim --peg square --strategy positional,hybrid,search,align --out $(SQUARE)/runs
	$(BIN)/dmpctl evaluate $(SQUARE)/runs --out $(SQUARE)/report
	$(BIN)/dmpctl generate $(SQUARE)/model.json --out $(SQUARE)/holes_unturned --yaw-spread 15 --seed 0 --unturned --no-plots
	$(BIN)/dmpctl execute $(SQUARE)/holes_unturned --driver sim --peg square --strategy positional,align --out $(SQUARE)/runs_unturned
	$(BIN)/dmpctl evaluate $(SQUARE)/runs_unturned --out $(SQUARE)/report_unturned

# The learning chain alone on the committed synthetic demonstrations (no simulation).
demo-fixtures: install
	rm -rf build/fixtures-demo
	$(BIN)/dmpctl convert fixtures/demos/*.csv --out build/fixtures-demo/task
	$(BIN)/dmpctl fit build/fixtures-demo/task/*.csv --out build/fixtures-demo/model.json
	$(BIN)/dmpctl generate build/fixtures-demo/model.json --out build/fixtures-demo/holes

clean:
	rm -rf build .pytest_cache

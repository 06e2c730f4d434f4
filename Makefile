# elastic-mocap: every target installs what it needs through `install`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache

.PHONY: help install test lint bench demo samples figures retime clean

help:
	@echo "make demo      the main job on sample_bvh/ (inspect, retime, blend, compare), results in out/"
	@echo "make test      the whole test suite"
	@echo "make install   .venv with the package and its dev extra; warms numba's kernel cache"
	@echo "make lint      ruff over pipeline, tests and bench; mypy over pipeline/ (strict on elastic/)"
	@echo "make bench     the benchmarks (bench/*.py), printing the figures of docs/design.md"
	@echo "make figures   the paper's 2-D experiments into out/figures/"
	@echo "make samples   regenerate sample_bvh/ bit for bit"
	@echo "make retime REF=ref.bvh DIR=clips/ [OUT=out/retimed] [ARGS='--workers 2']   batch-retime a folder"
	@echo "make clean     remove .venv, out/, caches"

# Byte-compile the package on every install: where PYTHONDONTWRITEBYTECODE is set (as on CI), every process
# would otherwise compile the modules it imports from source (23 in a retime: about 0.08 s of the command).
# Then warm numba's on-disk cache (.numba_cache): the first real command loads the kernels instead of compiling.
install: $(STAMP)
	@$(BIN)/python -m compileall -q pipeline
	@$(BIN)/python -m pipeline.elastic.warm

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: install
	$(BIN)/python -m pytest -q

# mypy (pyproject's [tool.mypy]): the whole package, elastic/ strictly.
lint: install
	$(BIN)/ruff check pipeline tests bench
	$(BIN)/mypy pipeline

bench: install
	$(BIN)/pip install --quiet -e '.[dev,bench]'
	for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

demo: install
	$(BIN)/elastic-mocap inspect sample_bvh/walk_6steps.bvh sample_bvh/walk_limp_late.bvh
	$(BIN)/elastic-mocap retime --reference sample_bvh/walk_6steps.bvh sample_bvh/walk_limp_late.bvh \
		-o out/retime/limp_on_6steps.bvh --usd out/retime/limp_on_6steps.usda --warp-out out/retime/warp.csv \
		--view out/retime/limp_on_6steps.html --plot out/retime/warp.png
	$(BIN)/elastic-mocap blend sample_bvh/walk_6steps.bvh sample_bvh/walk_obstacle.bvh --tau 0.5 \
		-o out/blend/obstacle_half.bvh --usd out/blend/obstacle_half.usda --view out/blend/obstacle_half.html
	$(BIN)/elastic-mocap compare sample_bvh/walk_6steps.bvh sample_bvh/walk_limp_late.bvh -o out/compare
	$(BIN)/elastic-mocap loop sample_bvh/walk_6steps.bvh -o out/loop/cycle.bvh --usd out/loop/cycle.usda
	@echo "demo outputs are in out/: open out/compare/index.html (or any .html) in a browser to watch them, the"
	@echo ".bvh in Blender, the .usda in usdview, the .png figures in out/compare"

samples: install
	$(BIN)/python -m pipeline.synth.samples sample_bvh

retime: install
	@test -n "$(REF)" -a -n "$(DIR)" || { echo "usage: make retime REF=ref.bvh DIR=clips/ [OUT=out/retimed] [ARGS='--workers 2']"; exit 2; }
	$(BIN)/elastic-mocap batch --reference $(REF) $(DIR) $(or $(OUT),out/retimed) $(ARGS)

figures: install
	$(BIN)/elastic-mocap curves -o out/figures --resolution full

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .numba_cache .numba_cache_generic
	find pipeline tests bench -name __pycache__ -type d -prune -exec rm -rf {} +

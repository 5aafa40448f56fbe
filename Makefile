# Entry points of the toolkit.  `make setup` is idempotent and every other
# target depends on it; `make demo` and `make test` are the two commands a new
# user runs (see README.md).

PY      := .venv/bin/python
PIP     := .venv/bin/pip
STAMP   := .venv/.setup-stamp

# make dataset defaults (override: make dataset SCENES=400 VIEWS=10 ...)
DATA    ?= data/clamps
SCENES  ?= 200
VIEWS   ?= 10
SEED    ?= 0
WORKERS ?= 2
EPOCHS  ?= 30
HELDOUT ?= data/clamps-heldout

.PHONY: setup test test-portable lint typecheck unit dataset heldout preview train-detector demo bench bench-demo

setup: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt pyproject.toml scripts/setup_system.sh scripts/check_render.py
	bash scripts/setup_system.sh
	test -x $(PY) || python3 -m venv .venv
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt -r requirements-dev.txt
	# the toolkit itself, editable (its dependencies are those just installed; nothing is fetched)
	$(PIP) install -q --no-deps --no-build-isolation -e .
	# sapien depends on opencv-python (GUI build); both ship the cv2 package.
	# Keep only the headless build so `import cv2` never needs an X server.
	$(PIP) uninstall -y -q opencv-python 2>/dev/null || true
	$(PIP) install -q --no-deps --force-reinstall opencv-python-headless==$$(grep -E '^opencv-python-headless==' requirements.txt | cut -d= -f3)
	$(PY) scripts/check_render.py
	touch $(STAMP)

lint: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .

typecheck: setup
	.venv/bin/mypy common geometry sim dataset datagen detector calibration pose learning demo recorder

# one BLAS thread per process: the suite's numpy work is small, and threaded
# OpenBLAS on 2 shared cores slows GMM fits many times over
unit: setup
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q

test: lint typecheck unit

# The suite again under other CPUs' numerics, emulated on this one (see README, "Portable results"):
# PyTorch's own kernels (ATEN_CPU_CAPABILITY), its MKL GEMMs and oneDNN convolutions (which dispatch on
# the CPU model, not on ATEN_CPU_CAPABILITY), OpenBLAS's kernels, numpy's SIMD loops and lavapipe's
# vector width.  A test that passes `make test` but fails here depends on bit-exact floats.
PORTABLE_1 := ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 \
	OPENBLAS_CORETYPE=Haswell LP_NATIVE_VECTOR_WIDTH=512 \
	NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
PORTABLE_2 := ATEN_CPU_CAPABILITY=default ONEDNN_MAX_CPU_ISA=SSE41 MKL_ENABLE_INSTRUCTIONS=SSE4_2 \
	OPENBLAS_CORETYPE=Sandybridge LP_NATIVE_VECTOR_WIDTH=256 \
	NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR AVX2 FMA3"

test-portable: setup
	$(PORTABLE_1) OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider
	$(PORTABLE_2) OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider

dataset: setup
	$(PY) -m datagen --out $(DATA) --scenes $(SCENES) --views $(VIEWS) --seed $(SEED) --workers $(WORKERS)

preview: setup
	$(PY) -m datagen --out data/preview --scenes 4 --views 4 --seed $(SEED) --workers $(WORKERS)
	$(PY) -m datagen show data/preview --out data/preview/preview.png

# a test split of other scenes (another seed) for the benchmarks
heldout: setup
	$(PY) -m datagen --out $(HELDOUT) --scenes 40 --views 10 --seed 1 --splits 0,0,1 --workers $(WORKERS)

# trains the shipped detector (detector/weights, package data) on the default dataset; continues a killed run
train-detector: dataset
	$(PY) -m detector train --data $(DATA) --out runs/detector --epochs $(EPOCHS) \
		$$(test -f runs/detector/last.pt && echo --resume)
	mkdir -p detector/weights
	cp runs/detector/best.pt runs/detector/metrics.csv runs/detector/args.json runs/detector/curves.png detector/weights/
	# the ONNX twin Detector.load() runs on a CPU; export_onnx writes it only if it matches PyTorch (parity check)
	$(PY) -m detector export --weights detector/weights/best.pt --out detector/weights/best.onnx --overwrite

demo: setup
	$(PY) -m demo

# the end-to-end benchmark: 200 episodes of the whole task, bin side random (see README)
EPISODES ?= 200
BENCH_SEED ?= 2032
bench-demo: setup
	$(PY) -m demo bench --episodes $(EPISODES) --seed $(BENCH_SEED) --workers $(WORKERS) --out runs/bench-demo \
		$$(test -f runs/bench-demo/bench.json && echo --resume)

bench: setup
	for b in bench/*.py; do $(PY) $$b || exit 1; done

# Two commands do all the set-up: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEMO_OUT ?= runs/demo
# MediaPipe Hands for the `mediapipe` perception backend (and its test): the newest
# wheel that still carries the hand models and installs beside numpy 2.
MEDIAPIPE := mediapipe==0.10.14 absl-py attrs flatbuffers "protobuf>=4.25.3,<5"
# openpi's websocket client (tests of the openpi protocol against the real client): it
# pins numpy<2, which neither its codec nor its client needs; msgpack and websockets
# come with the project's own dependencies (its dm-tree is not used by either).
OPENPI_CLIENT := openpi-client==0.1.2 typing_extensions

.PHONY: demo test install bench models diagram clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml constraints.txt
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e ".[test,bench]"
	$(PY) -m pip install --quiet --no-deps $(MEDIAPIPE)
	$(PY) -m pip install --quiet --no-deps $(OPENPI_CLIENT)
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m give_drake.simulate --out $(DEMO_OUT)

# Two workers: the suite is CPU-bound and single-threaded per test (conftest keeps
# each worker's torch / BLAS to one thread); about 13 min instead of 17 on 2 cores.
test: $(STAMP)
	$(PY) -m pytest -n 2

bench: $(STAMP)
	$(PY) -m give_drake.bench

models: $(STAMP)
	$(PY) models/generate_r1_lite.py

diagram: $(STAMP)
	$(PY) -m give_drake.draw_diagram

clean:
	rm -rf $(VENV) runs .pytest_cache

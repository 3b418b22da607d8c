# Each target builds .venv from the repo's own files when it is missing or stale.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
PY := $(VENV)/bin/python

.PHONY: test demo bench soak lint clean clean-numba sitl pictures

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

demo: $(STAMP)
	$(VENV)/bin/tacguide demo

bench: $(STAMP)
	$(PY) -m benchmarks.run

# Ten minutes of real-process flight back and forth (benchmarks/bench_soak.py; also in bench).
soak: $(STAMP)
	$(PY) -m benchmarks.run soak

lint: $(STAMP)
	$(VENV)/bin/ruff check common guidance protocol sitl service benchmarks tests
	$(PY) -m pytest -q tests/test_layers.py  # the import contract between the layers

clean:
	rm -rf $(VENV) build *.egg-info

# Numba's disk cache tracks only each function's own file: drop it after editing kernels.
clean-numba:
	find common guidance sitl protocol -name '*.nbi' -o -name '*.nbc' | xargs -r rm -f

sitl: $(STAMP)
	$(VENV)/bin/tacguide sitl --world lwall_cage --mavlink udpout:127.0.0.1:14550 \
	    --mavlink udpin:127.0.0.1:14540 --mocap udpout:127.0.0.1:51001

# Regenerates the README's pictures in docs/.
pictures: $(STAMP)
	$(VENV)/bin/tacguide demo --plant model --out docs
	$(VENV)/bin/tacguide fly --world lwall_cage --goal-name hidden --baseline --png docs/fly_lwall_hidden.png
	$(VENV)/bin/tacguide fly --world lwall_cage --goal-name hidden --plant sitl --png docs/fly_sitl_hidden.png
	$(VENV)/bin/tacguide plan --world lwall_cage --goal-name behind --png docs/plan_lwall_behind.png
	$(VENV)/bin/tacguide corridor --world lwall_cage --position 6.8,3.8,-1 --png docs/corridor_lwall.png

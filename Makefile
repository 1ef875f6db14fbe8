# BEVScope: the commands a user runs. `make test` is what CI runs.
PY := .venv/bin/python
SYNTH := data/nuscenes-synthetic

.PHONY: env test lint demo clean-env

# Idempotent: reuses the cached environment (and the built mmcv wheel).
env:
	bash tools/setup_env.sh

test: env
	$(PY) -m pytest tests -q

lint: env
	$(PY) -m flake8 projects tools tests configs setup.py
	$(PY) -m isort --check-only --diff projects tools tests configs setup.py
	$(PY) -m yapf --diff --recursive projects tools tests configs setup.py

demo: env
	bash tools/demo.sh

# Two entry points: `make demo` and `make test`. Both create .venv when missing and install hide into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# CPU build of PyTorch on these machines; elsewhere set TORCH_SPEC (e.g. TORCH_SPEC="torch" for the default CUDA build).
TORCH_SPEC ?= torch==2.13.0
export MUJOCO_GL ?= osmesa

.PHONY: install demo test clean

$(BIN)/hide: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(BIN)/hide

install: $(BIN)/hide

demo: install
	$(BIN)/hide demo

test: install
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info

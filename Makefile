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

# The main job on the shipped zoo and layouts: compose the zoo's ball planner and controller, evaluate
# them on the complex mazes and 50 random mazes (table, JSON, CSV), and render one episode per layout.
DEMO := demo-output
demo: install
	$(BIN)/hide zoo list
	$(BIN)/hide demo --out $(DEMO)

test: install
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info $(DEMO)

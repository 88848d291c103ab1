# hide in a container: one-shot runs of the CLI with the shipped zoo and layouts inside.
#
#   docker build -t hide .
#   docker run --rm hide eval ant --layouts complex-training
#   docker run --rm -v "$PWD/runs:/runs" hide train hide --agent ball --out /runs/x
#
# CPU PyTorch by default (PIP_EXTRA_INDEX_URL points pip at PyTorch's CPU wheels). For a GPU build:
#   docker build -t hide:cuda --build-arg PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cu126 .
# and `docker run --gpus all ...` (the CUDA wheels bring their own CUDA runtime). BASE_IMAGE may be any
# Debian-based image with Python >= 3.11. The install steps are those of the Makefile, in the same order
# (tests/test_docker.py checks it); only the interpreter's prefix differs.
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ARG TORCH_SPEC=torch==2.13.0
ARG PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu

# Headless rendering: OSMesa (CPU) by default, EGL for GPUs (MUJOCO_GL=egl). Versions follow the base
# image's Debian release (not pinned: DL3008 ignored).
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libosmesa6 libegl1 libgl1 \
    && rm -rf /var/lib/apt/lists/*

ENV MUJOCO_GL=osmesa \
    PYOPENGL_PLATFORM=osmesa \
    HIDE_HOME=/opt/hide \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH

WORKDIR /opt/hide
# As the Makefile: a virtual environment, pip upgraded, then torch. pip itself is upgraded unpinned, as the
# Makefile does, and torch is pinned through $TORCH_SPEC, which hadolint cannot see (DL3013 ignored).
# hadolint ignore=DL3013
RUN python -m venv /opt/venv \
    && python -m pip install --quiet --upgrade pip \
    && python -m pip install --quiet "$TORCH_SPEC"

# The package, the shipped zoo/ and layouts/ (see .dockerignore for what stays out).
COPY . /opt/hide
RUN python -m pip install --quiet -e ".[test]"

WORKDIR /work
ENTRYPOINT ["hide"]
CMD ["--help"]

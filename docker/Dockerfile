# augstudy for GPU nodes: CUDA runtime, the GL/EGL libraries MuJoCo renders through, the project, `study`.
# Build from the repository root:  docker build -f docker/Dockerfile -t augstudy .
# tests/test_docker.py keeps this file, docker/augstudy.def and pyproject.toml in step.
ARG BASE_IMAGE=nvidia/cuda:12.8.1-runtime-ubuntu24.04
FROM ${BASE_IMAGE}

# torch is installed on its own, from the CUDA wheel index, before the project: pyproject.toml only
# says torch>=2.2 so that CPU and GPU builds both satisfy it; this pin is the one CI uses (2.13.0).
ARG TORCH_VERSION=2.13.0
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cu128

# graphics: the NVIDIA container toolkit then mounts the driver's EGL library, which MuJoCo needs to
# render on the GPU (compute alone gives CUDA but no EGL device).
ENV DEBIAN_FRONTEND=noninteractive \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics \
    MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    PYTHONUNBUFFERED=1 \
    PATH=/opt/venv/bin:$PATH

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3 python3-venv python3-pip git ca-certificates \
        libegl1 libgl1 libglvnd0 libopengl0 libgles2 libosmesa6 \
    && rm -rf /var/lib/apt/lists/*

# glvnd picks the EGL vendor from this file; the toolkit mounts the library, not always the file.
RUN mkdir -p /usr/share/glvnd/egl_vendor.d \
    && echo '{"file_format_version": "1.0.0", "ICD": {"library_path": "libEGL_nvidia.so.0"}}' \
        > /usr/share/glvnd/egl_vendor.d/10_nvidia.json

RUN python3 -m venv /opt/venv \
    && pip install --no-cache-dir "torch==${TORCH_VERSION}" --index-url "${TORCH_INDEX_URL}"

WORKDIR /opt/augstudy
COPY pyproject.toml README.md ./
COPY agent ./agent
COPY study ./study
COPY grids ./grids
COPY docker/smoke.sh ./docker/smoke.sh
# The project's own declared dependencies, from pyproject.toml (torch is already satisfied).
RUN pip install --no-cache-dir . && study --help > /dev/null

WORKDIR /work
ENTRYPOINT ["study"]
CMD ["doctor"]

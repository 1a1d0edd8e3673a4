# The image of cluster/kuberay-rayjob.yaml: coevo installed exactly as the Makefile installs it, and the spectral
# basis built in. Build from the repository root:  docker build -f cluster/Dockerfile -t REGISTRY/coevo:0.1.0 .
FROM python:3.11-slim

# make runs the install; wget and bash are what KubeRay's probes and the Ray start scripts call.
RUN apt-get update -q && apt-get install -y -q --no-install-recommends make wget bash \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml Makefile README.md ./
COPY coevo ./coevo
RUN make install PYTHON=python3 && rm -rf /root/.cache/pip
ENV PATH=/app/.venv/bin:$PATH \
    MUJOCO_GL=disable

# The basis the job's config names (design.basis=/app/results/basis/basis.npz); a few minutes of CPU at build time.
RUN coevo basis --if-missing

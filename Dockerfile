# One image for every OPTIMA service: `optima serve <service>` is the entrypoint (router, actor, inference,
# buffer, learner); compose and Kubernetes pick the service with the command.
#
#   make image                        the CPU build of torch (default), staged from deploy/wheelhouse/
#   docker build --build-arg TORCH=torch==2.13.0 --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 .
#                                     the CUDA build, for GPU nodes
#
# One stage, and the wheels and sources are bind-mounted into the RUN steps rather than copied: a copied wheel
# or a second stage's copy of the environment is a layer the builder writes (and tars) once more, which doubled
# the disk a build needs: podman peaked 9.2 GB above the start with two stages, 4.2 GB with this one.
ARG BASE=python:3.11-slim
FROM ${BASE}
ARG TORCH=torch==2.13.0+cpu
ARG TORCH_INDEX=
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN useradd --create-home --uid 10001 --user-group optima \
 && mkdir -p /data /secrets /etc/optima \
 && chown optima:optima /data /secrets
# torch first, from the staged wheel (make image puts the CPU wheel in deploy/wheelhouse/) or TORCH_INDEX
RUN --mount=type=bind,source=deploy/wheelhouse,target=/wheelhouse \
    python -m venv /opt/optima \
 && /opt/optima/bin/pip install --find-links /wheelhouse ${TORCH_INDEX:+--extra-index-url "$TORCH_INDEX"} "$TORCH"
# then the package with the dependencies it declares (pyproject.toml), nothing else; the sources are copied to a
# scratch folder inside this step because the build writes beside them. podman keys a step's cache on its text,
# not on what a bind mount holds: SOURCES (tools/sources_digest.sh; make image and the compose test pass it) is in the
# step so that changed sources rebuild it
ARG SOURCES=unknown
RUN --mount=type=bind,target=/context \
    echo "sources $SOURCES" && mkdir /tmp/src && cp -r /context/pyproject.toml /context/README.md /context/optima /context/services /tmp/src/ \
 && find /tmp/src -name __pycache__ -prune -exec rm -rf {} + \
 && /opt/optima/bin/pip install /tmp/src && rm -rf /tmp/src \
 && /opt/optima/bin/optima serve --help >/dev/null \
 && cd / && /opt/optima/bin/python -c "import numpy as np; from optima.config import ScenarioConfig; from optima.sim.core import IntersectionVecEnv; env = IntersectionVecEnv(ScenarioConfig(), num_envs=1); env.reset(seed=0); env.step(np.zeros((1, 40, 2)))" \
 && find /opt/optima -name '*.pyc' -path '*/tests/*' -delete
# numba's compiled kernels were cached at build time beside the package; on another CPU it recompiles here
ENV PATH=/opt/optima/bin:$PATH PYTHONUNBUFFERED=1 NUMBA_CACHE_DIR=/tmp/numba OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
USER optima
WORKDIR /data
EXPOSE 7447 9100
ENTRYPOINT ["optima", "serve"]
CMD ["--help"]

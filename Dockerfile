# One image for every OPTIMA service: `optima serve <service>` is the entrypoint (router, actor, inference,
# buffer, learner); compose and Kubernetes pick the service with the command.
#
#   make image                        the CPU build of torch (default), staged from deploy/wheelhouse/
#   docker build --build-arg TORCH=torch==2.13.0 --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 .
#                                     the CUDA build, for GPU nodes
ARG BASE=python:3.11-slim

FROM ${BASE} AS build
# torch first, from the staged wheel (make image puts the CPU wheel in deploy/wheelhouse/) or TORCH_INDEX
ARG TORCH=torch==2.13.0+cpu
ARG TORCH_INDEX=
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/optima
COPY deploy/wheelhouse/ /wheelhouse/
RUN /opt/optima/bin/pip install --find-links /wheelhouse ${TORCH_INDEX:+--extra-index-url "$TORCH_INDEX"} "$TORCH"
# then the package with the dependencies it declares (pyproject.toml), nothing else
COPY pyproject.toml README.md /src/
COPY optima /src/optima
COPY services /src/services
RUN /opt/optima/bin/pip install /src \
 && /opt/optima/bin/optima serve --help >/dev/null \
 && cd / && /opt/optima/bin/python -c "import numpy as np; from optima.config import ScenarioConfig; from optima.sim.core import IntersectionVecEnv; env = IntersectionVecEnv(ScenarioConfig(), num_envs=1); env.reset(seed=0); env.step(np.zeros((1, 40, 2)))" \
 && find /opt/optima -name '*.pyc' -path '*/tests/*' -delete

FROM ${BASE}
RUN useradd --create-home --uid 10001 --user-group optima \
 && mkdir -p /data /secrets /etc/optima \
 && chown optima:optima /data /secrets
COPY --from=build /opt/optima /opt/optima
# numba's compiled kernels were cached at build time beside the package; on another CPU it recompiles here
ENV PATH=/opt/optima/bin:$PATH PYTHONUNBUFFERED=1 NUMBA_CACHE_DIR=/tmp/numba OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
USER optima
WORKDIR /data
EXPOSE 7447 9100
ENTRYPOINT ["optima", "serve"]
CMD ["--help"]

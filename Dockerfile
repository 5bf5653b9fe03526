# Reproduction image for a CUDA node (e.g. an A100):
#   docker build -t prediflow .
#   docker run --gpus all -v "$PWD/outputs:/app/outputs" -v "$PWD/multirun:/app/multirun" \
#     -v "$PWD/.cache:/app/.cache" prediflow \
#     python train.py -m experiment=paper trainer=gpu refiner=flow,det,gcn robot_cond=true,false
# The volumes keep the run folders (outputs/, multirun/) and the cache (simulated datasets and
# trained predictors, PREDIFLOW_CACHE below) after the container exits.
# No data and no secrets inside: the default dataset is simulated on first use; W&B stays
# offline unless WANDB_API_KEY is passed and logger.wandb.offline=false is set.
#
# torch and CUDA come from the base image, pinned by its tag. TORCH_VERSION and CUDA_VERSION
# name the same versions (tests/e2e/test_docker.py checks that the tag, these two and pyproject's
# torch range agree). pip installs the project with torch constrained to TORCH_VERSION, so it
# fails instead of replacing the image's CUDA build, and the last step of that RUN checks the
# installed torch: the base image's version, a CUDA build of CUDA_VERSION, inside pyproject's range.
FROM pytorch/pytorch:2.5.1-cuda12.4-cudnn9-runtime

ARG TORCH_VERSION=2.5.1
ARG CUDA_VERSION=12.4
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 WANDB_MODE=offline \
    PREDIFLOW_CACHE=/app/.cache/prediflow
WORKDIR /app
COPY pyproject.toml README.md ./
COPY prediflow ./prediflow
COPY hydra_plugins ./hydra_plugins
COPY conf ./conf
COPY sweeps ./sweeps
COPY train.py pretrain.py evaluate.py ./
COPY examples ./examples
COPY scripts ./scripts
RUN echo "torch==${TORCH_VERSION}" > /tmp/torch-constraint.txt \
    && PIP_CONSTRAINT=/tmp/torch-constraint.txt pip install --no-cache-dir -e '.[dev,slurm]' \
    && rm /tmp/torch-constraint.txt \
    && python -c "import tomllib, torch; \
from packaging.requirements import Requirement; \
deps = tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']; \
req = next(r for r in map(Requirement, deps) if r.name == 'torch'); \
version = torch.__version__.split('+')[0]; \
assert version == '${TORCH_VERSION}', f'torch {torch.__version__}, not ${TORCH_VERSION}'; \
assert req.specifier.contains(version), f'torch {version} is outside pyproject {req}'; \
cuda = torch.version.cuda or 'none'; \
assert cuda.startswith('${CUDA_VERSION}'), f'torch CUDA {cuda}, not ${CUDA_VERSION}'; \
print('torch', torch.__version__, 'CUDA', cuda, 'satisfies', req)"
COPY tests ./tests
CMD ["python", "-m", "pytest", "-m", "not slow", "-q"]

# One image for every component: `docker run IMAGE agent --agent miner-0 ...`
# The wheel is built where a C compiler is, so it carries the agent's kernels compiled
# ahead of time (moomdp/learners/aot.py); the slim image that runs it needs no compiler.
FROM python:3.11 AS wheel
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY moomdp ./moomdp
COPY env_server ./env_server
COPY agent_node ./agent_node
COPY orchestrator ./orchestrator
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /wheels .

FROM python:3.11-slim
COPY --from=wheel /wheels /wheels
# The env server and orchestrator compile their kernels just in time: compile them once
# at build time, into a cache every container can read.
ENV NUMBA_CACHE_DIR=/var/cache/numba
RUN pip install --no-cache-dir /wheels/*.whl && rm -r /wheels && useradd --create-home moomdp \
    && python -c "from moomdp.app.launch import run_loopback; from moomdp.core.config import RunConfig; \
[run_loopback(RunConfig(algorithm=a, trials=1, episodes=2)) for a in ('dooq', 'maql')]" \
    && python -c "from moomdp.core import compiled; assert compiled.built()[0], compiled.built()[1]" \
    && chown -R moomdp /var/cache/numba
USER moomdp
ENTRYPOINT ["moomdp"]

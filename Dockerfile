# One image for every component: `docker run IMAGE agent --agent miner-0 ...`
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY moomdp ./moomdp
COPY env_server ./env_server
COPY agent_node ./agent_node
COPY orchestrator ./orchestrator
# Compile the kernels once at build time, into a cache every container can read.
ENV NUMBA_CACHE_DIR=/var/cache/numba
RUN pip install --no-cache-dir . && useradd --create-home moomdp \
    && python -c "from moomdp.launch import run_loopback; from moomdp.config import RunConfig; \
[run_loopback(RunConfig(algorithm=a, trials=1, episodes=2)) for a in ('dooq', 'maql')]" \
    && chown -R moomdp /var/cache/numba
USER moomdp
ENTRYPOINT ["moomdp"]

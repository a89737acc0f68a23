# One image for every component: `docker run IMAGE agent --agent miner-0 ...`
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY moomdp ./moomdp
COPY env_server ./env_server
COPY agent_node ./agent_node
COPY orchestrator ./orchestrator
RUN pip install --no-cache-dir . && useradd --create-home moomdp
USER moomdp
ENTRYPOINT ["moomdp"]

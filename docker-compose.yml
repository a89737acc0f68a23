# The distributed run in containers: the official Zenoh router, the env server, three
# miners and the orchestrator. Multicast does not cross a Docker bridge, so every
# component connects to the router service explicitly. Results land in ./moomdp-out.
#   docker compose up --build
x-component: &component
  build: .
  depends_on: [router]
  restart: on-failure  # a component that starts before the router is listening retries

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]

  env-server:
    <<: *component
    command: ["env-server", "--run-id", "goldmine", "--connect", "tcp/router:7447"]

  miner-0:
    <<: *component
    command: ["agent", "--agent", "miner-0", "--run-id", "goldmine", "--connect", "tcp/router:7447"]

  miner-1:
    <<: *component
    command: ["agent", "--agent", "miner-1", "--run-id", "goldmine", "--connect", "tcp/router:7447"]

  miner-2:
    <<: *component
    command: ["agent", "--agent", "miner-2", "--run-id", "goldmine", "--connect", "tcp/router:7447"]

  orchestrator:
    <<: *component
    restart: "no"
    command: ["orchestrator", "--run-id", "goldmine", "--connect", "tcp/router:7447",
              "--trials", "5", "--episodes", "1000", "--out", "/out"]
    volumes: ["./moomdp-out:/out"]

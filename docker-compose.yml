# The csm job service: one server with its SQLite store on a volume, and workers.
#   CSM_CLIENT_TOKEN=... CSM_WORKER_TOKEN=... docker compose up --scale worker=4
# The server listens on 0.0.0.0 inside its container, so both tokens are required.
services:
  server:
    build:
      context: .
      dockerfile_inline: |
        FROM rust:1.95 AS build
        WORKDIR /src
        COPY . .
        RUN cargo build --release --locked -p csm
        FROM debian:trixie-slim
        COPY --from=build /src/target/release/csm /usr/local/bin/csm
        WORKDIR /data
    image: csm:local
    command: ["csm", "serve", "--listen", "0.0.0.0:8080", "--db", "/data/csm.sqlite"]
    environment:
      CSM_CLIENT_TOKEN: ${CSM_CLIENT_TOKEN:?set CSM_CLIENT_TOKEN}
      CSM_WORKER_TOKEN: ${CSM_WORKER_TOKEN:?set CSM_WORKER_TOKEN}
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - csm-db:/data
    stop_signal: SIGTERM
  worker:
    image: csm:local
    depends_on: [server]
    command: ["csm", "work", "--server", "http://server:8080"]
    environment:
      CSM_WORKER_TOKEN: ${CSM_WORKER_TOKEN:?set CSM_WORKER_TOKEN}
    stop_signal: SIGTERM
    stop_grace_period: 60s
volumes:
  csm-db:

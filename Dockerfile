# Multi-stage build of the lienm service. SQLite is compiled into the binary (libsqlite3-sys,
# bundled), so the runtime image needs no database package.
# Note: this machine has no Docker engine; the file is written for CI/CD elsewhere and was not
# built here.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock rust-toolchain.toml ./
COPY src src
COPY migrations migrations
COPY jobs jobs
COPY examples examples
RUN cargo build --release --locked --bin lienm

FROM debian:bookworm-slim AS runtime
RUN useradd --system --home /data lienm && mkdir -p /data && chown lienm /data
COPY --from=build /src/target/release/lienm /usr/local/bin/lienm
COPY --from=build /src/jobs /opt/lienm/jobs
USER lienm
WORKDIR /data

# The worker image (docker build --target worker): `lienm worker` against the database in
# LIENM_DB (a postgres:// URL, e.g. from a Kubernetes Secret), no port; arguments after the
# image name are the worker's (deploy/README.md). SIGTERM is a planned stop.
FROM runtime AS worker
ENTRYPOINT ["lienm", "worker"]
CMD ["--concurrency", "1"]

# The service (the default target).
FROM runtime AS serve
EXPOSE 8080
# Inside a container the service must listen beyond loopback, so it refuses to start without a
# bearer token: docker run -e LIENM_TOKEN=$(openssl rand -hex 32) ... (or append --insecure on a
# network nobody else reaches). SIGTERM (docker stop) is a planned stop: jobs resume at the next start.
ENTRYPOINT ["lienm", "serve", "--db", "/data/lienm.db", "--bind", "0.0.0.0:8080"]

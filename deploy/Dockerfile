# syntax=docker/dockerfile:1
# Multi-stage build with cargo-chef: dependencies are cached in their own
# layer, so a change to travd's code rebuilds only travd.
FROM rust:1.95-slim-bookworm AS chef
RUN cargo install cargo-chef --locked --version 0.1.71
WORKDIR /src

FROM chef AS planner
COPY . .
RUN cargo chef prepare --recipe-path recipe.json

FROM chef AS builder
COPY --from=planner /src/recipe.json recipe.json
RUN cargo chef cook --release --locked --recipe-path recipe.json
COPY . .
RUN cargo build --release --locked --bin travd

FROM debian:bookworm-slim AS runtime
RUN useradd --system --uid 10001 --home-dir /var/lib/travd --create-home travd
COPY --from=builder /src/target/release/travd /usr/local/bin/travd
USER travd
WORKDIR /var/lib/travd
VOLUME ["/var/lib/travd"]
# REST, gRPC, operations (health and metrics).
EXPOSE 8080 50051 9090
ENV TRAVD_DATA_DIR=/var/lib/travd/store \
    TRAVD_CONFIG=/etc/travd/travd.toml \
    TRAVD_LOG_FORMAT=json
ENTRYPOINT ["/usr/local/bin/travd", "serve"]

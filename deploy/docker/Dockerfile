# saarti in a container: the `saarti` command and the five stage binaries beside it (the launcher of
# `run --mode ipc` starts the stages from the folder of the running executable).
#
#   docker build -f deploy/docker/Dockerfile -t saarti:0.1.0 .
#   docker run --rm --shm-size=256m saarti:0.1.0 run --mode ipc
#
# Not built here: the development machine has no Docker engine. docs/CONTAINERS.md says what to share
# between containers (/dev/shm, /tmp/iceoryx2) and why.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p saarti --bins

FROM debian:bookworm-slim
COPY --from=build /src/target/release/saarti /src/target/release/plant /src/target/release/publisher \
    /src/target/release/sampler /src/target/release/checker /src/target/release/optimizer /usr/local/bin/
# iceoryx2 keeps its service and node files here; share it (and /dev/shm) with the containers and host
# processes that should see the pipeline's services
RUN mkdir -p /tmp/iceoryx2
ENTRYPOINT ["saarti"]
CMD ["run"]

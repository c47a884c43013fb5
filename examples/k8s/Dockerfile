# A small image with the cf-scan binary (release build).
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin cf-scan

FROM debian:bookworm-slim
COPY --from=build /src/target/release/cf-scan /usr/local/bin/cf-scan
ENTRYPOINT ["cf-scan"]

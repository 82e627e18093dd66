# shelld in a container: Debian bookworm, built with the same scripts/install-deps.sh as a
# host build, run as a non-root user. Build from the repository root:
#   docker build -f docker/Dockerfile -t shelld .      (or: docker compose -f docker/compose.yaml up)
FROM debian:bookworm-slim AS build
WORKDIR /src
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN ./scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN make build/shelld

# Runtime: only the shared libraries shelld links against, plus curl for the health check.
FROM debian:bookworm-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libembree3-3 libdraco7 libmicrohttpd12 libcjson1 libgmp10 libpng16-16 libgomp1 libhiredis0.14 \
      libstdc++6 curl ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin shelld
COPY --from=build /src/build/shelld /usr/local/bin/shelld
COPY --from=build /src/openapi.yaml /usr/local/share/shelld/openapi.yaml
USER shelld
ENV SHELLD_HOST=0.0.0.0 SHELLD_PORT=8080
EXPOSE 8080
# shelld drains on SIGTERM (running jobs get --drain-timeout, 30 s by default).
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=15s --timeout=3s --start-period=5s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["/usr/local/bin/shelld"]

# shelld with docker compose:  docker compose -f docker/compose.yaml up --build
# Set SHELLD_TOKEN in the environment (or an .env file) to require a bearer token.
services:
  shelld:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: shelld:latest
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      SHELLD_WORKERS: "2"
      SHELLD_QUEUE: "16"
      SHELLD_MAX_UPLOAD: "64M"
      SHELLD_JOB_TIMEOUT: "300"
      SHELLD_RESULT_TTL: "3600"
      SHELLD_MAX_RESULTS_BYTES: "1G"
      SHELLD_TOKEN: "${SHELLD_TOKEN:-}"
    read_only: true
    tmpfs:
      - /tmp
    stop_grace_period: 45s
    restart: unless-stopped

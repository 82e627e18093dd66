# N shelld nodes sharing one job queue on Redis, behind nginx (docs/DEPLOY.md):
#   docker compose -f docker/compose.redis.yaml up --build --scale shelld=3
# Clients talk to http://127.0.0.1:8080 (nginx); any node answers for any job. Set
# SHELLD_TOKEN in the environment (or an .env file) to require a bearer token.
services:
  redis:
    image: redis:7-bookworm
    # the queue and results are working data: no persistence needed (a restart loses the
    # jobs in flight, which clients see as 404 and resubmit); keep memory bounded
    command: ["redis-server", "--save", "", "--appendonly", "no",
              "--maxmemory", "3gb", "--maxmemory-policy", "noeviction"]
    restart: unless-stopped
  shelld:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: shelld:latest
    depends_on: [redis]
    environment:
      SHELLD_QUEUE_URL: "redis://redis:6379/0"
      SHELLD_QUEUE_PREFIX: "shellmesh:"
      SHELLD_WORKERS: "2"
      SHELLD_QUEUE: "64"
      SHELLD_CLAIM_TIMEOUT: "30"
      SHELLD_MAX_ATTEMPTS: "3"
      SHELLD_MAX_UPLOAD: "64M"
      SHELLD_JOB_TIMEOUT: "300"
      SHELLD_RESULT_TTL: "3600"
      SHELLD_MAX_RESULTS_BYTES: "2G"
      SHELLD_TOKEN: "${SHELLD_TOKEN:-}"
      # every request comes from nginx: the per-address limit must hold all of its
      # connections (nginx limits the clients themselves)
      SHELLD_MAX_CONNS_PER_IP: "1024"
      SHELLD_CONN_RESERVE: "0"
    read_only: true
    tmpfs:
      - /tmp
    stop_grace_period: 45s
    restart: unless-stopped
  lb:
    image: nginx:1.25-bookworm
    depends_on: [shelld]
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
    ports:
      - "127.0.0.1:8080:8080"
    restart: unless-stopped

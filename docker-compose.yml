# Production-style deployment: Redis (store and broker), the API, and N workers.
#   HAVSIM_API_KEYS=key1,key2 docker compose up --build --scale worker=4
# Redis keeps an append-only file (appendonly yes) on a named volume and never evicts
# (maxmemory-policy noeviction), so an accepted job survives a restart. Workers hold no state:
# scale them freely; a worker that dies mid-job has its job requeued by another's lease reaper.
x-havsim: &havsim
  image: havsim:latest
  build: .
  restart: unless-stopped
  depends_on:
    redis:
      condition: service_healthy
  environment: &havsim-env
    HAVSIM_REDIS_URL: redis://redis:6379/0
    HAVSIM_LEASE_S: "60"
    HAVSIM_MAX_ATTEMPTS: "3"
    HAVSIM_SOFT_TIME_LIMIT_S: "3600"
    HAVSIM_HARD_TIME_LIMIT_S: "3900"
    HAVSIM_VISIBILITY_TIMEOUT_S: "7800"

services:
  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec",
              "--maxmemory-policy", "noeviction"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  api:
    <<: *havsim
    command: ["havsim", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *havsim-env
      HAVSIM_API_KEYS: ${HAVSIM_API_KEYS:?set HAVSIM_API_KEYS to comma-separated bearer tokens}
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz')"]
      interval: 10s
      timeout: 3s
      retries: 5

  worker:
    <<: *havsim
    command: ["havsim", "worker", "--concurrency", "1"]
    # Celery's warm shutdown finishes the running job. The grace period covers the hard time
    # limit, so a redeploy waits for running jobs instead of killing them: a killed job's lease
    # expires, another worker's reaper requeues it, and the kill costs one of its attempts.
    # (`docker compose stop -t 0` stops at once at that price.)
    stop_grace_period: 66m

volumes:
  redis-data:

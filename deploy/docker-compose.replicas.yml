# More than one machine's worth: PostgreSQL and two travd replicas behind
# one address (nginx: REST on 8080, gRPC on 50051).
#   docker compose -f deploy/docker-compose.replicas.yml up --build
# Each replica also keeps its own operations port (9091, 9092) for probes
# and scrapes. The password here is an example: set your own.
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: travd
      POSTGRES_PASSWORD: travd-example-password
      POSTGRES_DB: travd
    volumes:
      - travd-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "travd", "-d", "travd"]
      interval: 2s
      retries: 30
    restart: unless-stopped
  travd-a: &replica
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: travd:latest
    # The first replica to start loads the demo library into the empty
    # database; the other finds data there and leaves it.
    command: ["--demo"]
    environment:
      TRAVD_STORE: postgres://travd:travd-example-password@postgres:5432/travd
      TRAVD_HTTP: 0.0.0.0:8080
      TRAVD_GRPC: 0.0.0.0:50051
      TRAVD_OPS: 0.0.0.0:9090
    volumes:
      - ./travd.toml:/etc/travd/travd.toml:ro
    ports:
      - "9091:9090"
    depends_on:
      postgres:
        condition: service_healthy
    stop_signal: SIGTERM
    stop_grace_period: 60s
    restart: unless-stopped
  travd-b:
    <<: *replica
    ports:
      - "9092:9090"
  front:
    image: nginx:1.27
    volumes:
      - ./nginx-replicas.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "8080:8080"
      - "50051:50051"
    depends_on: [travd-a, travd-b]
    restart: unless-stopped
volumes:
  travd-postgres: {}
